"""Inference timing of the two exports side by side: the same trained model written as `model.onnx`
(onnxruntime) and `model.ts` (TorchScript), timed on the same frames, on the same thread count, in
alternating runs (so load from other processes on a shared machine hits both alike). For bench/train;
no stage imports it."""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline.learning.model_io import (
    EXPORT_FILE,
    ONNX_FILE,
    TrainedModel,
    export_onnx,
    export_torchscript,
    load_export,
)


@dataclass(frozen=True)
class ExportTiming:
    """One runtime's figures: single-frame latency (median, p95, ms) and batch throughput (frames/s,
    the best of the timed batches: the least disturbed by other processes)."""

    runtime: str
    latency_ms: float
    latency_p95_ms: float
    batch_frames_per_s: float
    batch_size: int
    threads: int


def time_exports(model: TrainedModel, frames: np.ndarray, threads: int = 1, latency_runs: int = 300,
                 batch_size: int = 64, batch_runs: int = 10, warmup: int = 20) -> list[ExportTiming]:
    """Export `model` both ways into a temporary folder and time each on uint8 `frames` (N, H, W, 3) at
    its `image_size`: `latency_runs` single frames, then `batch_runs` batches of `batch_size` (frames
    repeated when there are fewer). `threads` is set for torch and onnxruntime alike and restored after.
    Returns the ONNX figures first, then the TorchScript ones."""
    if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[1:] != (*model.image_size, 3):
        raise ValueError(f"expected uint8 frames (N, {model.image_size[0]}, {model.image_size[1]}, 3), "
                         f"got {frames.dtype} {frames.shape}")
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        with tempfile.TemporaryDirectory(prefix="export-bench-") as tmp:
            export_onnx(Path(tmp) / ONNX_FILE, model)
            export_torchscript(Path(tmp) / EXPORT_FILE, model)
            exports = [load_export(Path(tmp) / name, threads=threads) for name in (ONNX_FILE, EXPORT_FILE)]
        batch = np.resize(frames, (batch_size, *frames.shape[1:]))  # repeats the frames to fill a batch
        for export in exports:  # allocator, kernel selection, caches
            for i in range(warmup):
                export.predict(frames[i % len(frames)])
            export.predict(batch)
        single: list[list[float]] = [[] for _ in exports]
        batched: list[list[float]] = [[] for _ in exports]
        for i in range(latency_runs):  # the runtimes in turn, so a burst of outside load hits both alike
            for export, times in zip(exports, single, strict=True):
                times.append(_ms(export.predict, frames[i % len(frames)]))
        for _ in range(batch_runs):
            for export, times in zip(exports, batched, strict=True):
                times.append(_ms(export.predict, batch))
    finally:
        torch.set_num_threads(previous)
    return [ExportTiming(export.runtime, statistics.median(lat), sorted(lat)[int(0.95 * (len(lat) - 1))],
                         1000 * batch_size / min(runs), batch_size, threads)
            for export, lat, runs in zip(exports, single, batched, strict=True)]


def _ms(predict: Callable[[np.ndarray], np.ndarray], frames: np.ndarray) -> float:
    start = time.perf_counter()
    predict(frames)
    return (time.perf_counter() - start) * 1000


def format_timings(timings: list[ExportTiming]) -> str:
    """A small table, ratios against the first row (ONNX)."""
    first = timings[0]
    lines = [f"{'runtime':>12} {'lat ms':>7} {'p95 ms':>7} {'lat x':>6} {'batch fps':>10} {'fps x':>6}"]
    for t in timings:
        lines.append(f"{t.runtime:>12} {t.latency_ms:>7.3f} {t.latency_p95_ms:>7.3f} "
                     f"{t.latency_ms / first.latency_ms:>6.2f} {t.batch_frames_per_s:>10.0f} "
                     f"{t.batch_frames_per_s / first.batch_frames_per_s:>6.2f}")
    lines.append(f"({first.threads} thread(s), batches of {first.batch_size})")
    return "\n".join(lines)
