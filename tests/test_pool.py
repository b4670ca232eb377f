"""The stages' worker pool: every job's result once, under its index, with the worker's own state; a
job's error reaches the caller as it was."""

from __future__ import annotations

import os

import pytest

from pipeline.runtime.pool import run_jobs
from testing.jobs import fail_on_three, setup, square


@pytest.mark.parametrize("workers", [1, 3])
def test_every_job_comes_back_once_under_its_index(workers: int) -> None:
    jobs = list(range(7))
    results = list(run_jobs(square, jobs, workers, setup, (100,)))
    assert sorted(index for index, _ in results) == jobs
    assert {index: value for index, (value, _) in results} == {job: job * job + 100 for job in jobs}
    pids = {pid for _, (_, pid) in results}
    assert (pids == {os.getpid()}) == (workers == 1)  # inline with one worker, in other processes else


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_raises_its_error_in_the_caller(workers: int) -> None:
    with pytest.raises(OSError, match="No space left") as caught:
        list(run_jobs(fail_on_three, list(range(6)), workers, setup, (0,)))
    assert caught.value.errno == 28 and caught.value.filename == "bag3"


def test_idle_runs_while_no_result_arrives() -> None:
    calls: list[None] = []
    list(run_jobs(slow, [0.3, 0.3], 2, setup, (0,), idle=lambda: calls.append(None), idle_s=0.05))
    assert calls


def slow(state: object, seconds: float) -> float:
    import time

    time.sleep(seconds)
    return seconds
