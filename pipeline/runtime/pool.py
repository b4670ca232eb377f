"""The worker pool of the stages that simulate: each worker process is set up once (`setup`, e.g. loading
the model) and runs jobs with what that returned; results come back as they finish. One worker runs
the jobs inline, in this process, in their order."""

from __future__ import annotations

import multiprocessing as mp
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

State = TypeVar("State")
Job = TypeVar("Job")
Result = TypeVar("Result")

PR_SET_PDEATHSIG = 1  # linux/prctl.h

_state: Any = None  # in a worker process: what `setup` returned there


def run_jobs(work: Callable[[State, Job], Result], jobs: Sequence[Job], workers: int,
             setup: Callable[..., State], setup_args: tuple[Any, ...] = (), *,
             idle: Callable[[], None] | None = None, idle_s: float = 0.5) -> Iterator[tuple[int, Result]]:
    """(index into `jobs`, `work(state, job)`) for every job, `state` being `setup(*setup_args)` of the
    process that runs it: over min(workers, len(jobs)) forked processes in the order the jobs finish,
    inline in job order when that is one. `idle()` runs every `idle_s` seconds no result arrives.

    A job's exception is raised here as it was (an OSError stays an OSError) and the pool is terminated.
    Workers ignore Ctrl-C (the parent's to handle: one message, no trace per worker) and, on Linux, die
    with the parent, even killed with -9: an orphan would go on writing outputs nothing lists.
    """
    if workers <= 1 or len(jobs) <= 1:
        state = setup(*setup_args)
        for index, job in enumerate(jobs):
            yield index, work(state, job)
        return
    # fork: the stages' parents hold no PyBullet client and have run no torch op, so it is safe and cheap.
    context = mp.get_context("fork")
    with context.Pool(min(workers, len(jobs)), _init_worker, (setup, setup_args)) as pool:
        results = pool.imap_unordered(_run, [(work, index, job) for index, job in enumerate(jobs)],
                                      chunksize=1)
        while True:
            try:
                item = results.next(timeout=idle_s)
            except mp.TimeoutError:
                if idle is not None:
                    idle()
                continue
            except StopIteration:
                return
            yield item


def _init_worker(setup: Callable[..., Any], setup_args: tuple[Any, ...]) -> None:
    global _state
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    _state = setup(*setup_args)


def _run(task: tuple[Callable[[Any, Any], Any], int, Any]) -> tuple[int, Any]:
    work, index, job = task
    return index, work(_state, job)
