"""Jobs for the executors' contract tests (the local pool's and Ray's): importable wherever a worker runs."""

from __future__ import annotations

import os
import time


def setup(offset: int) -> tuple[int, int]:
    """A worker's state: the offset, and the process that made it."""
    return offset, os.getpid()


def square(state: tuple[int, int], job: int) -> tuple[int, int]:
    """job^2 + the state's offset, and the process that ran it."""
    offset, setup_pid = state
    assert setup_pid == os.getpid()  # the state was made in the process that runs the job
    return job * job + offset, os.getpid()


def fail_on_three(state: object, job: int) -> int:
    """A full disk at job 3; the others take a moment, so the failure arrives while they run."""
    if job == 3:
        raise OSError(28, "No space left on device", f"bag{job}")
    time.sleep(0.2)
    return job
