"""Per-stage monitoring: wall time, CPU time, throughput and peak memory, written with the stage's
metrics."""

from __future__ import annotations

import json
import resource
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from pipeline.runtime.atomic import atomic_write_text


def peak_rss_mib() -> float:
    """Peak resident memory of this process and its finished children, in MiB."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, children) / 1024.0  # ru_maxrss is KiB on Linux


def cpu_seconds() -> float:
    """User + system CPU time of this process and its finished (waited-for) children: a stage's worker
    processes count once they end, as they do before its monitor closes."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class StageMonitor:
    """Context manager timing a stage; `record(count, unit)` sets its throughput."""

    def __init__(self, stage: str) -> None:
        self.stage = stage
        self.count = 0.0
        self.unit = "items"
        self._start = 0.0
        self._cpu_start = 0.0
        self.wall_s = 0.0
        self.cpu_s = 0.0

    def __enter__(self) -> StageMonitor:
        self._start = time.perf_counter()
        self._cpu_start = cpu_seconds()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.wall_s = time.perf_counter() - self._start
        self.cpu_s = cpu_seconds() - self._cpu_start

    def record(self, count: float, unit: str) -> None:
        self.count, self.unit = float(count), unit

    def summary(self) -> dict[str, Any]:
        """The `stage` block of the metrics file (call after the `with` block)."""
        wall = self.wall_s or (time.perf_counter() - self._start)
        cpu = self.cpu_s or (cpu_seconds() - self._cpu_start)
        return {
            "wall_s": round(wall, 3),
            "cpu_s": round(cpu, 3),  # over wall_s: how many cores the stage kept busy
            "throughput": round(self.count / wall, 3) if wall > 0 else 0.0,
            "throughput_unit": f"{self.unit}/s",
            "items": self.count,
            "peak_rss_mib": round(peak_rss_mib(), 1),
        }


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """Write a metrics/manifest JSON atomically (never a half-written file on a crash)."""
    atomic_write_text(path, json.dumps(payload, indent=2, sort_keys=True, allow_nan=True) + "\n")
