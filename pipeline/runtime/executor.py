"""Where the fan-out stages (acquire, drive) run their jobs, the `executor` group: `local`, this
machine's process pool (pipeline/runtime/pool.py), or `ray`, one Ray task per job on a Ray cluster or on
a Ray started here. Both give (index, result) as jobs finish, the stages put the results in plan order,
so no output depends on the executor.

Ray is an optional extra (`pip install -e .[ray]`), imported only when a run asks for it. On Ray each
worker process runs `setup(*setup_args)` once per run and keeps its state for the run's other jobs; a
worker that dies mid-task (killed, out of memory, its node lost) has its task run again, up to
`executor.ray.max_retries` times. A job's own exception is never retried (the jobs are deterministic, it
would fail again): it reaches the caller as it was, and the run's other tasks are cancelled.
"""

from __future__ import annotations

import logging
import os
import re
import secrets
import shutil
import socket
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from omegaconf import DictConfig, OmegaConf

from pipeline.runtime import pool
from pipeline.runtime.config import build_settings, container
from pipeline.runtime.errors import ConfigError, ExecutorError

State = TypeVar("State")
Job = TypeVar("Job")
Result = TypeVar("Result")

KINDS = ("local", "ray")
INSTALL_HINT = "pip install -e .[ray]"

_state: tuple[str, Any] | None = None  # in a Ray worker process: (run token, what `setup` returned there)


@dataclass(frozen=True)
class RaySettings:
    """How to reach Ray and what each task reserves there."""

    address: str = ""  # "": start a Ray on this machine; "auto": the one `ray start` joined; ray://host:10001
    num_cpus: float = 1.0  # CPUs each task reserves: one simulator process is one core busy
    max_retries: int = 3  # runs again of a task whose worker died


@dataclass(frozen=True)
class ExecutorSettings:
    kind: str = "local"
    ray: RaySettings = field(default_factory=RaySettings)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"executor.kind = {self.kind!r}: expected one of {', '.join(KINDS)}")

    @property
    def shares_files(self) -> bool:
        """Whether the workers write where the stage reads: local processes do; Ray's may run on other
        machines, so what they make comes back through Ray's object store."""
        return self.kind == "local"


def executor_settings(cfg: DictConfig) -> ExecutorSettings:
    """The run's `executor` group; the local pool when the configuration has none."""
    group = OmegaConf.select(cfg, "executor", default=None)
    if group is None:
        return ExecutorSettings()
    return build_settings(ExecutorSettings, container(group), "executor")


def run_jobs(executor: ExecutorSettings, work: Callable[[State, Job], Result], jobs: Sequence[Job],
             workers: int, setup: Callable[..., State], setup_args: tuple[Any, ...] = (), *,
             idle: Callable[[], None] | None = None, idle_s: float = 0.5) -> Iterator[tuple[int, Result]]:
    """(index into `jobs`, `work(state, job)`) for every job as it finishes, on the executor's machines:
    `pool.run_jobs`'s contract for both kinds. `workers` is the stage's setting: local, the processes (0:
    one per core); on Ray, the most tasks in flight (0: as many as the cluster takes) and, where this run
    starts its own Ray, its number of CPUs."""
    if executor.kind == "local":
        yield from pool.run_jobs(work, jobs, workers or os.cpu_count() or 1, setup, setup_args, idle=idle,
                                 idle_s=idle_s)
    else:
        yield from _ray_jobs(executor.ray, work, jobs, workers, setup, setup_args, idle, idle_s)


def start(executor: ExecutorSettings, workers: int = 0) -> None:
    """Connect to Ray now when the executor is `ray` (nothing for `local`): an unreachable cluster or a
    missing install fails before the stage shows any progress."""
    if executor.kind == "ray":
        connect(executor.ray, workers)


def import_ray() -> Any:
    """The `ray` module, or one ExecutorError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ExecutorError(f"executor.kind = ray: Ray is not installed here ({INSTALL_HINT})") from None
    return ray


def connect(settings: RaySettings, workers: int = 0) -> Any:
    """This process connected to Ray (kept when already connected); returns the `ray` module. An empty
    address starts a Ray of `workers` CPUs (0: every core) on this machine, without the dashboard."""
    ray = import_ray()
    if ray.is_initialized():
        return ray
    options: dict[str, Any] = {"logging_level": logging.WARNING}
    if settings.address:
        _check_reachable(settings.address)
        options["address"] = settings.address
    else:
        options.update(address="local", num_cpus=workers or None, include_dashboard=False)
    try:
        ray.init(**options)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ExecutorError(f"executor.ray.address = {settings.address!r}: cannot connect to Ray ({reason})"
                            ) from None
    return ray


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A `host:port` or `ray://host:port` address answers on its port; else one ExecutorError at once
    (ray.init waits minutes for it). `auto` is left to Ray, which fails at once without a cluster."""
    match = re.fullmatch(r"(?:ray://)?(\[[^]]+\]|[^:/]+):(\d+)", address)
    if match is None:
        return
    host, port = match.group(1).strip("[]"), int(match.group(2))
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        raise ExecutorError(f"executor.ray.address = {address!r}: nothing answers at {host}:{port} "
                            f"({exc.strerror or exc}); is `ray start` running there?") from None


def _ray_jobs(settings: RaySettings, work: Callable[[Any, Any], Any], jobs: Sequence[Any], workers: int,
              setup: Callable[..., Any], setup_args: tuple[Any, ...], idle: Callable[[], None] | None,
              idle_s: float) -> Iterator[tuple[int, Any]]:
    if not jobs:
        return
    ray = connect(settings, workers)
    lost = (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError, ray.exceptions.OutOfMemoryError,
            ray.exceptions.ObjectLostError, ray.exceptions.LocalRayletDiedError)
    token = secrets.token_hex(8)  # a worker's state from an earlier run is never reused for this one
    prepared = ray.put((setup, setup_args))  # in the object store once, not once per task
    task = ray.remote(_task).options(num_cpus=settings.num_cpus, max_retries=settings.max_retries,
                                     retry_exceptions=False, name=f"{work.__module__}.{work.__qualname__}")
    limit = workers if workers > 0 else len(jobs)
    todo = iter(enumerate(jobs))
    pending: dict[Any, int] = {}

    def submit() -> None:
        for index, job in todo:
            pending[task.remote(token, prepared, work, index, job)] = index
            if len(pending) >= limit:
                return

    try:
        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=idle_s)
            if not ready:
                if idle is not None:
                    idle()
                continue
            ref = ready[0]
            index = pending.pop(ref)
            try:
                _, result, error = ray.get(ref)
            except lost as exc:
                raise ExecutorError(f"job {index} ({jobs[index]!r:.80}): its Ray worker was lost "
                                    f"{settings.max_retries + 1} times (executor.ray.max_retries = "
                                    f"{settings.max_retries}): {str(exc).strip().splitlines()[0]}") from None
            del ref
            if error is not None:
                raise error
            submit()
            yield index, result
    finally:
        for ref in pending:  # a failed job, an error of the caller's or Ctrl-C: stop the rest
            ray.cancel(ref, force=True)


def _task(token: str, prepared: tuple[Callable[..., Any], tuple[Any, ...]], work: Callable[[Any, Any], Any],
          index: int, job: Any) -> tuple[int, Any, BaseException | None]:
    """One job in a Ray worker: (index, result, None), or (index, None, the job's exception) so that it is
    raised in the caller as it was and not retried as a lost worker would be."""
    global _state
    if _state is None or _state[0] != token:
        setup, setup_args = prepared
        _state = None  # the last run's state is freed before this one's is made
        _state = (token, setup(*setup_args))
    try:
        return index, work(_state[1], job), None
    except Exception as exc:
        return index, None, exc


@contextmanager
def scratch_dir(prefix: str, root: Path | None = None) -> Iterator[Path]:
    """A fresh folder in `root` (this machine's temporary directory), removed when the block ends; first,
    those of the same prefix whose process is gone (a worker killed mid-job) are removed, so none piles up."""
    root = Path(tempfile.gettempdir()) if root is None else Path(root)
    pattern = re.compile(rf"{re.escape(prefix)}-(\d+)-[0-9a-f]+")
    for candidate in root.glob(f"{prefix}-*"):
        match = pattern.fullmatch(candidate.name)
        if match and not _alive(int(match.group(1))):
            shutil.rmtree(candidate, ignore_errors=True)
    folder = root / f"{prefix}-{os.getpid()}-{secrets.token_hex(4)}"
    folder.mkdir()
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True
