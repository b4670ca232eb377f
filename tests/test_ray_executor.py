"""The `ray` executor on a real local Ray (two CPUs, no dashboard): the acquire stage's bags and the drive
stage's results byte for byte those of `executor=local`, bag reuse unchanged, a worker killed mid-world
retried with no partial bag left, a job's error reaching the caller as it was; and the sweep settings
(`dvc exp run --queue -S executor=ray -S executor.ray.address=...`) accepted by the params validation."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pytest

from pipeline import drive
from pipeline.acquire import acquire
from pipeline.bags.names import PARTIAL_SUFFIX, find_bags
from pipeline.bags.transfer import bag_files, write_bag_files
from pipeline.labelling.labels import grid_from_cfg
from pipeline.runtime import config
from pipeline.runtime.errors import BagError, ConfigError, ExecutorError
from pipeline.runtime.executor import ExecutorSettings, RaySettings, executor_settings, run_jobs, scratch_dir
from testing.jobs import fail_on_three, setup, square

ray = pytest.importorskip("ray", reason="Ray, the optional extra `pip install -e .[ray]`, is not installed")

RAY = ExecutorSettings("ray", RaySettings())
SMALL = ["profile=tiny", "acquire.bags=2", "acquire.bags_per_world=1", "acquire.heldout.bags=1",
         "acquire.validation_family.bags=0", "acquire.recording_distance=1.0"]
ONE_WORLD = ["profile=tiny", "acquire.bags=2", "acquire.bags_per_world=2", "acquire.heldout.bags=0",
             "acquire.validation_family.bags=0", "acquire.patrol.loops=0", "acquire.recording_distance=1.0"]


@pytest.fixture(scope="module")
def worker_tmp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The Ray workers' temporary directory, where their scratch folders are made."""
    return tmp_path_factory.mktemp("ray-workers-tmp")


@pytest.fixture(scope="module", autouse=True)
def local_ray(worker_tmp: Path) -> Iterator[None]:
    """A local Ray of two CPUs for this module, shut down at its end; the stages use it (they keep a
    connection they find). This module's helpers travel by value: the workers cannot import tests/."""
    ray.init(num_cpus=2, include_dashboard=False, runtime_env={"env_vars": {"TMPDIR": str(worker_tmp)}})
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    ray.shutdown()


def _bags(directory: Path) -> dict[str, dict[str, bytes]]:
    """Every bag under `directory` as its files' bytes."""
    return {path.name: bag_files(path) for path in find_bags(directory)}


@pytest.fixture(scope="module")
def local_bags(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("local")
    acquire(config.compose([*SMALL, "acquire.workers=1"]), root / "bags", root / "report")
    return root / "bags"


def test_acquire_on_ray_writes_the_local_runs_bags_byte_for_byte_and_reuses_them(local_bags: Path,
                                                                                  tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    metrics = acquire(config.compose([*SMALL, "executor=ray"]), bags, tmp_path / "report")
    assert metrics["executor"] == "ray" and metrics["bags_recorded"] == 4
    assert metrics["frames_recorded"] == metrics["frames"] > 0  # the bar's count: every bag's frames
    assert _bags(bags) == _bags(local_bags)
    assert (bags / "manifest.json").read_bytes() == (local_bags / "manifest.json").read_bytes()
    stamps = {path.name: path.stat().st_mtime_ns for path in find_bags(bags)}
    again = acquire(config.compose([*SMALL, "executor=ray", "acquire.bags=3"]), bags, tmp_path / "report")
    assert again["bags_reused"] == 4 and again["bags_recorded"] == 1
    assert {name: (bags / name).stat().st_mtime_ns for name in stamps} == stamps


@pytest.mark.faults
def test_a_ray_worker_killed_mid_world_is_retried_and_leaves_no_partial_bag(tmp_path: Path,
                                                                            worker_tmp: Path) -> None:
    """A world of two bags: its worker is killed (SIGKILL) once its first bag is finished in the scratch
    folder; Ray runs the world again and the stage ends with the local run's bags, nothing else."""
    killed: list[int] = []
    stop = threading.Event()

    def kill_mid_world() -> None:
        while not stop.is_set() and not killed:
            for scratch in worker_tmp.glob("acquire-*-*"):
                finished = [p for p in scratch.iterdir() if p.is_dir() and not p.name.startswith(".")]
                pid = int(scratch.name.split("-")[1])
                try:
                    if finished and psutil.Process(pid).cmdline()[0].startswith("ray::"):  # a Ray worker's
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                        break
                except (psutil.NoSuchProcess, ProcessLookupError, IndexError):
                    continue  # gone (finished) meanwhile
            time.sleep(0.02)

    killer = threading.Thread(target=kill_mid_world, daemon=True)
    killer.start()
    try:
        metrics = acquire(config.compose([*ONE_WORLD, "executor=ray"]), tmp_path / "ray", tmp_path / "r1")
    finally:
        stop.set()
        killer.join()
    assert killed, "the world finished before its worker could be killed"
    acquire(config.compose([*ONE_WORLD, "acquire.workers=1"]), tmp_path / "local", tmp_path / "r2")
    assert metrics["bags"] == 2 and _bags(tmp_path / "ray") == _bags(tmp_path / "local")
    assert not list((tmp_path / "ray").glob(f"*{PARTIAL_SUFFIX}"))
    assert sorted(p.name for p in (tmp_path / "ray").iterdir()) == sorted([*_bags(tmp_path / "local"),
                                                                          "manifest.json"])
    with scratch_dir("acquire", worker_tmp):  # the killed worker's scratch folder goes with the next one
        pass
    assert not list(worker_tmp.glob(f"acquire-{killed[0]}-*"))


DRIVE = ["drive.arms=[oracle,blind]", "drive.loops.validation=1", "drive.loops.test=1", "drive.loops.small=0",
         "drive.oracle_loops.validation=1", "drive.oracle_loops.test=1", "drive.oracle_loops.small=0",
         "drive.loops.blind=1", "drive.families=[sparse]", "drive.validation_families=[dense]",
         "loop.timeout_s=12"]
TIMINGS = ("stage", "workers")  # the run's clock and process count: the only figures that may differ


def test_drive_on_ray_gives_the_local_results(tmp_path: Path, stage_paths: list[str]) -> None:
    outputs = {}
    for executor, workers in (("local", 1), ("ray", 0)):
        out = tmp_path / executor
        drive.run(config.compose([*stage_paths, *DRIVE, f"executor={executor}", f"drive.workers={workers}",
                                  f"paths.reports.drive={out}", f"paths.model={tmp_path / 'no-model'}"]))
        metrics = json.loads((out / "metrics.json").read_text())
        outputs[executor] = ((out / "table.csv").read_bytes(), (out / "failures.csv").read_bytes(),
                             {key: value for key, value in metrics.items() if key not in TIMINGS})
    assert outputs["ray"] == outputs["local"]
    assert outputs["ray"][2]["episodes"] == 3


@pytest.fixture(scope="module")
def export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small, untrained LeNet exported by the real export code at the camera's size."""
    from testing.exports import write_untrained_export

    return write_untrained_export(tmp_path_factory.mktemp("model"), grid_from_cfg(config.compose()))


def test_drive_workers_on_ray_load_the_model_from_bytes_sent_along(export: Path) -> None:
    """The camera arm's export is read on the stage's machine and loaded from a scratch copy in each
    worker, which may not see `paths.model`: the prototype test's predictions are the local run's."""
    context = drive.make_context(config.compose(), export)
    jobs: list[drive.EpisodeJob | drive.PrototypeJob] = [drive.PrototypeJob("distances")]
    [(kind, predictions, truths)] = drive.run_all(jobs, context, 1, RAY)
    [(_, local_predictions, local_truths)] = drive.run_all(jobs, context, 1)
    assert kind == "distances" and predictions.shape == local_predictions.shape
    assert (predictions == local_predictions).all() and (truths == local_truths).all()


# --- the executor's contract, as the local pool's (testing/jobs.py) -------------------------------------


@pytest.mark.parametrize("workers", [0, 1])
def test_every_job_comes_back_once_under_its_index_with_its_workers_state(workers: int) -> None:
    jobs = list(range(7))
    results = list(run_jobs(RAY, square, jobs, workers, setup, (100,)))
    assert sorted(index for index, _ in results) == jobs
    assert {index: value for index, (value, _) in results} == {job: job * job + 100 for job in jobs}
    assert os.getpid() not in {pid for _, (_, pid) in results}
    again = list(run_jobs(RAY, square, jobs, workers, setup, (5,)))  # a new run: a new state everywhere
    assert {index: value for index, (value, _) in again} == {job: job * job + 5 for job in jobs}


def test_a_failing_job_raises_its_error_as_it_was() -> None:
    with pytest.raises(OSError, match="No space left") as caught:
        list(run_jobs(RAY, fail_on_three, list(range(8)), 2, setup, (0,)))
    assert type(caught.value) is OSError and caught.value.errno == 28 and caught.value.filename == "bag3"


def test_idle_runs_while_no_result_arrives() -> None:
    calls: list[None] = []
    list(run_jobs(RAY, fail_on_three, [0, 1], 2, setup, (0,), idle=lambda: calls.append(None), idle_s=0.02))
    assert calls


# --- settings, bag transfer ------------------------------------------------------------------------------

def test_the_sweep_settings_pass_the_params_validation_and_bad_ones_name_their_key() -> None:
    """What `dvc exp run --queue -S executor=ray -S executor.ray.address=...` composes into params.yaml."""
    cfg = config.composed(["executor=ray", "executor.ray.address=ray://head:10001",
                           "executor.ray.num_cpus=0.5"])
    assert executor_settings(cfg) == ExecutorSettings("ray", RaySettings("ray://head:10001", 0.5, 3))
    assert executor_settings(config.composed()) == ExecutorSettings()  # the default: the local pool
    with pytest.raises(ConfigError, match=r"executor\.ray\.num_cpus"):
        config.composed(["executor=ray", "executor.ray.num_cpus=0"])
    with pytest.raises(ConfigError, match=r"executor\.kind = 'dask'"):
        executor_settings(config.composed(["executor.kind=dask"]))


@pytest.mark.faults
def test_a_cluster_address_where_nothing_answers_is_one_line_at_once(tmp_path: Path) -> None:
    with socket.socket() as probe:  # a port just freed: nothing listens there
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    result = subprocess.run(
        [sys.executable, "-m", "pipeline.acquire", "profile=tiny", "executor=ray",
         f"executor.ray.address=127.0.0.1:{port}", f"paths.bags={tmp_path / 'bags'}",
         f"paths.reports.acquire={tmp_path / 'report'}"],
        capture_output=True, text=True, timeout=120, cwd=Path(__file__).resolve().parents[1])
    assert result.returncode == 1
    assert result.stderr.strip().splitlines()[-1] == (
        f"acquire: error: executor.ray.address = '127.0.0.1:{port}': nothing answers at 127.0.0.1:{port} "
        "(Connection refused); is `ray start` running there?")
    assert not (tmp_path / "bags").exists() or not find_bags(tmp_path / "bags")


def test_without_ray_installed_the_run_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails as where it is not installed
    with pytest.raises(ExecutorError, match=r"pip install -e \.\[ray\]"):
        list(run_jobs(RAY, square, [1], 1, setup, (0,)))


def test_bag_files_round_trip_and_never_overwrite(make_bag: Any, tmp_path: Path) -> None:
    bag = make_bag("run0")
    files = bag_files(bag)
    write_bag_files(tmp_path / "copy" / "run0", files)
    assert bag_files(tmp_path / "copy" / "run0") == files and not list((tmp_path / "copy").glob(".*"))
    with pytest.raises(BagError, match="exists already"):
        write_bag_files(tmp_path / "copy" / "run0", files)
    with pytest.raises(BagError, match="outside the bag folder"):
        write_bag_files(tmp_path / "copy" / "evil", {"../x": b""})
