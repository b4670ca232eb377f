"""A complete fake reports/ tree as the stages write it (metrics, CSVs, small PNGs, videos), for the report.

The default numbers describe a healthy run that trips no monitoring check; tests change what they need.
"""

from __future__ import annotations

import csv
import io
import json
import struct
import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from pipeline.evaluation.intervals import wilson_interval

POSITIONS, RANGES = 4, 3
FAMILIES = ("sparse", "dense", "unknown")  # the test loops' families
VALIDATION_FAMILIES = ("sparse", "dense", "novel")
# (set, arm, families, episodes per family, closed loops per family)
DRIVE_RUNS = [("val", "camera", VALIDATION_FAMILIES, 10, 8), ("val", "oracle", VALIDATION_FAMILIES, 10, 10),
              ("test", "camera", FAMILIES, 20, 16), ("test", "oracle", FAMILIES, 20, 20),
              ("test", "blind", FAMILIES, 5, 0), ("small", "camera", FAMILIES, 10, 3),
              ("small", "oracle", FAMILIES, 10, 10)]


def png(width: int = 8, height: int = 6) -> bytes:
    """A valid one-colour RGB PNG, small enough to write many of in a test."""
    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    scanlines = b"".join(b"\x00" + bytes((40, 120, 200)) * width for _ in range(height))
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    body = chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(scanlines)) + chunk(b"IEND", b"")
    return b"\x89PNG\r\n\x1a\n" + body


def _stage_block(wall_s: float, items: float, unit: str) -> dict[str, Any]:
    return {"wall_s": wall_s, "cpu_s": 1.5 * wall_s, "throughput": items / wall_s,
            "throughput_unit": f"{unit}/s", "items": items, "peak_rss_mib": 512.0}


def drive_groups() -> list[tuple[str, str, str, int, int]]:
    """(set, arm, family or `all`, episodes, closed loops) of the drive fixture, in table.csv's order."""
    return [(loops, arm, family, n * (len(families) if family == "all" else 1),
             closed * (len(families) if family == "all" else 1))
            for loops, arm, families, n, closed in DRIVE_RUNS for family in [*families, "all"]]


def _failure_counts(arm: str, failed: int) -> tuple[int, int, int]:
    """(head_on, side_swipe, misjudged): half the camera's collisions were perception misses."""
    misjudged = failed // 2 if arm == "camera" else 0
    return failed - misjudged, 0, misjudged


def healthy_metrics() -> dict[str, dict[str, Any]]:
    """The metrics.json of every stage for a small run without bottleneck or anomaly."""
    drive: dict[str, Any] = {}
    for loops, arm, family, n, closed in drive_groups():
        key = f"{loops}_{arm}_success_rate" + ("" if family == "all" else f"_{family}")
        drive[key] = closed / n
        drive[f"{key}_ci95"] = [round(v, 4) for v in wilson_interval(closed, n)]
    split_block = {
        "frames": 220, "auc_per_range": [0.8, 0.95, 0.82], "auc_per_range_ci95": [[0.75, 0.85]] * RANGES,
        "auc_per_distance": [0.9, 0.88, 0.86, 0.84], "auc_per_distance_ci95": [[0.8, 0.95]] * POSITIONS,
        "nan_cells": 0, "nan_cell_list": [], "groups": 11, "min_row_distance_m": 3.0,
        "min_row_auc_ci95": [0.8, 0.88],
    }
    val_block = {**split_block, "per_family": {
        "dense": {"frames": 150, "bags": 8, "groups": 8, "auc_mean": 0.9, "auc_mean_ci95": [0.86, 0.93]},
        "novel": {"frames": 70, "bags": 3, "groups": 3, "auc_mean": 0.81, "auc_mean_ci95": [0.7, 0.9]}}}
    return {
        "acquire": {
            "bags": 6, "bags_reused": 0, "bags_recorded": 6, "frames": 1200, "frames_recorded": 1200,
            "frames_per_s": 8.0, "render_ms": 60.0, "scan_ms": 140.0, "limit_frames_per_s": 10.0,
            "limit_ratio": 0.8, "collisions": 0, "state_timeouts": {},
            "bags_per_family": {"dense": 4, "unknown": 2}, "workers": 2,
            "stage": _stage_block(40.0, 1200, "frames"),
        },
        "extract": {
            "frames": {"kept": 1100, "dropped_by_reason": {"no_sync": 60}, "duplicate_messages_dropped": {},
                       "frames_per_s": 55.0},
            "bags": {"used": 6, "skipped": 0, "skipped_reasons": {},
                     "per_split": {"train": 4, "val": 1, "test": 1},
                     "invalid_beam_fraction": {"rec_03": 0.002}},  # bags with any, worst first
            "labels": {
                "unknown_fraction_per_distance": [0.05, 0.1, 0.15, 0.2],
                "unplaced_fraction_per_distance": [0.0, 0.01, 0.02, 0.02],
                "positive_rate_per_cell": [[0.1, 0.3, None]] * POSITIONS,
                "positive_rate_per_range": [0.1, 0.3, 0.1],
                "positive_rate": 0.17,
                "invalid_beams": {"nan": 120, "below_min": 0, "above_max": 0, "total": 120, "beams": 60000,
                                  "fraction": 0.002, "labels_masked": 0},
            },
            "stage": _stage_block(20.0, 1100, "frames"),
        },
        "train": {
            "best_epoch": 3, "epochs": 4, "best_val_loss": 0.2, "final_train_loss": 0.18,
            "samples_per_s": 300.0, "device": "cpu", "stage": _stage_block(30.0, 9000, "samples"),
        },
        "evaluate": {
            "mean_auc_val": 0.87, "mean_auc_val_ci95": [0.84, 0.9], "test_unknown_auc_mean": 0.71,
            "test_unknown_auc_mean_ci95": [0.6, 0.8], "val": val_block, "test_unknown": split_block,
            "val_min_row_auc": 0.84, "test_unknown_min_row_auc": 0.84,
            "distances": [0.75, 1.5, 2.25, 3.0], "stage": _stage_block(5.0, 220, "frames"),
        },
        "drive": {**drive, "control_step_ms_mean": 3.5, "episodes": 285,
                  "stage": _stage_block(5.0, 285, "episodes")},
    }


# (train, val) loss per epoch: the validation loss has levelled off, the generalization error is flat.
HEALTHY_LOSSES = [(0.5, 0.45), (0.3, 0.26), (0.2, 0.21), (0.2, 0.208), (0.199, 0.209)]


def write_reports(
    root: Path,
    changes: Mapping[str, Mapping[str, Any]] | None = None,
    without: Iterable[str] = (),
    losses: list[tuple[float, float]] = HEALTHY_LOSSES,
) -> Path:
    """Write `root/reports/` and return it.

    `changes` replaces top-level metrics per stage (`{"acquire": {"collisions": 3}}`); `without` names
    files relative to reports/ to leave out (`"train/loss.png"`, or `"train"` for the whole stage).
    """
    reports = root / "reports"
    metrics = healthy_metrics()
    for stage, update in (changes or {}).items():
        metrics[stage].update(update)
    files = {f"{stage}/metrics.json": json.dumps(values).encode() for stage, values in metrics.items()}
    for figure in ("extract/preview.png", "train/loss.png", "train/generalization.png",
                   "evaluate/auc_heatmap.png", "evaluate/roc.png", "evaluate/predictions.png"):
        files[figure] = png()
    files["train/loss.csv"] = _csv(
        ["epoch", "train_loss", "val_loss", "generalization_error"],
        [[epoch, t, v, round(v - t, 6)] for epoch, (t, v) in enumerate(losses, start=1)],
    )
    files["evaluate/auc.csv"] = _csv(
        ["split", "distance_index", "distance", "range", "auc", "n_pos", "n_neg"],
        [[split, k, 0.75 * (k + 1), r, 0.8, 20, 60]
         for split in ("val", "test_unknown") for k in range(POSITIONS) for r in range(RANGES)],
    )
    files["drive/table.csv"] = _csv(
        ["set", "arm", "family", "episodes", "successes", "success_rate", "ci95_low", "ci95_high",
         "collisions", "waypoints_reached", "time_s", "path_over_shortest", "min_clearance_m",
         "head_on", "side_swipe", "misjudged", "timeout", "stuck"],
        [[loops, arm, family, n, closed, closed / n, *wilson_interval(closed, n), n - closed, 0.9,
          80.0 if closed else "nan", 1.3 if closed else "nan", 0.05,
          *_failure_counts(arm, n - closed), 0, 0]  # no timeouts
         for loops, arm, family, n, closed in drive_groups()],
    )
    files["drive/prototype.json"] = json.dumps({
        "empty": {"frames": 20, "max": 0.31, "p95_frame_max": 0.2, "limit": 0.5, "passed": True},
        "distances": {
            "cases": [{"distance_m": d, "predicted_row": k, "true_row": k, "within_two_rows": True}
                      for k, d in enumerate((0.75, 1.5, 2.25))],
            "within_two_rows_fraction": 1.0, "pass_fraction": 0.7, "passed": True,
        },
        "unknown": {"family": "unknown", "per_family": {"unknown": {"auc": 0.66}}, "pass_auc": 0.7,
                    "passed": False},
    }).encode()
    files["drive/drive.mp4"] = files["drive/bag_predictions.mp4"] = b"\x00\x00\x00\x18ftypmp42"
    left_out = set(without)
    for name, content in files.items():
        if name in left_out or name.split("/")[0] in left_out:
            continue
        path = reports / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
    return reports


def _csv(header: list[str], rows: list[list[Any]]) -> bytes:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return text.getvalue().encode()
