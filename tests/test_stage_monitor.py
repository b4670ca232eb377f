"""The stage monitor's CPU time counts the stage's worker processes, not only its own thread."""

from __future__ import annotations

import multiprocessing as mp
import time

from pipeline.runtime.monitor import StageMonitor


def _spin(seconds: float) -> None:
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


def test_cpu_time_includes_finished_worker_processes() -> None:
    with StageMonitor("test") as monitor:
        workers = [mp.get_context("fork").Process(target=_spin, args=(0.3,)) for _ in range(2)]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
    summary = monitor.summary()
    # two children each spent 0.3 s of CPU while this process only waited
    assert summary["cpu_s"] >= 0.55
    assert summary["wall_s"] > 0


def test_an_idle_stage_spends_little_cpu() -> None:
    with StageMonitor("test") as monitor:
        time.sleep(0.3)
    summary = monitor.summary()
    assert summary["cpu_s"] < 0.5 * summary["wall_s"]
