"""Running label statistics over the bags of one extraction (known labels per distance, positives per
cell, invalid beams) and their summary for the stage's metrics."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pipeline.extraction.labelling import LabelledRun
from pipeline.labelling.labels import INVALID_KINDS


class LabelStatistics:
    """Running counts for the metrics: known labels per distance, positives per cell, invalid beams."""

    def __init__(self, positions: int, ranges: int) -> None:
        self.frames = 0
        self.straight_frames = 0
        self.dropped_frames = 0
        self.known = np.zeros((positions, ranges), dtype=np.int64)
        self.positive = np.zeros((positions, ranges), dtype=np.int64)
        self.within_recording = np.zeros(positions, dtype=np.int64)
        self.placed = np.zeros(positions, dtype=np.int64)  # known among those within the recording
        self.dropped: dict[str, int] = {}
        self.duplicate_messages: dict[str, int] = {}
        self.beams = 0
        self.invalid_beams = dict.fromkeys(INVALID_KINDS, 0)
        self.masked_by_invalid_beams = 0  # placed labels left unknown: too few valid beams in the range
        self.invalid_beam_fraction: dict[str, float] = {}  # per bag name

    def add(self, run: LabelledRun, duplicates: dict[str, int], name: str, straight: bool) -> None:
        """`straight`: the bag drives straight runs, so a label it cannot place is an odometry or
        tolerance failure; a patrol's turns leave labels unplaced by design and are not counted.
        `name`: the bag's, for its invalid-beam fraction in the metrics."""
        self.frames += len(run.labels)
        self.dropped_frames += run.dropped
        self.known += run.mask.sum(axis=0)
        if straight:
            self.straight_frames += len(run.labels)
            self.within_recording += run.within_recording.sum(axis=0)
            self.placed += (run.within_recording & run.placed).sum(axis=0)
        self.positive += (run.labels.astype(bool) & run.mask).sum(axis=0)
        for key, value in run.dropped_by_reason.items():
            self.dropped[key] = self.dropped.get(key, 0) + value
        for key, value in duplicates.items():
            self.duplicate_messages[key] = self.duplicate_messages.get(key, 0) + value
        self.beams += run.beams
        for key, value in run.invalid_beams.items():
            self.invalid_beams[key] += value
        self.masked_by_invalid_beams += int((run.placed[:, :, None] & ~run.mask).sum())
        self.invalid_beam_fraction[name] = sum(run.invalid_beams.values()) / max(run.beams, 1)

    def summary(self) -> dict[str, Any]:
        with np.errstate(invalid="ignore", divide="ignore"):
            cell_rate = self.positive / self.known
            range_rate = self.positive.sum(axis=0) / self.known.sum(axis=0)
        unknown = 1.0 - self.known[:, 0] / max(self.frames, 1)
        beyond = 1.0 - self.within_recording / max(self.straight_frames, 1)
        # No frame whose run went on for d_k: nothing the odometry could have failed to place.
        placed = self.placed / np.maximum(self.within_recording, 1)
        invalid = sum(self.invalid_beams.values())
        unplaced = np.where(self.within_recording > 0, 1.0 - placed, 0.0)
        return {
            "unknown_fraction_per_distance": [round(float(u), 4) for u in unknown],
            # Of the straight runs' frames: the run had ended (structural), odometry failed the tolerances.
            "straight_run_frames": self.straight_frames,
            "beyond_recording_fraction_per_distance": [round(float(b), 4) for b in beyond],
            "unplaced_fraction_per_distance": [round(float(u), 4) for u in unplaced],
            "positive_rate_per_cell": _rounded(cell_rate),
            "positive_rate_per_range": _rounded(range_rate),
            "positive_rate": round(float(self.positive.sum() / max(self.known.sum(), 1)), 4),
            # Laser beams within the span that were NaN, below range_min or above range_max (REP 117).
            "invalid_beams": {**self.invalid_beams, "total": invalid, "beams": self.beams,
                              "fraction": round(invalid / max(self.beams, 1), 6),
                              "labels_masked": self.masked_by_invalid_beams},
        }

    def bags_with_invalid_beams(self) -> dict[str, float]:
        """Invalid-beam fraction of each bag that had any, worst first (a healthy run lists none)."""
        some = {name: f for name, f in self.invalid_beam_fraction.items() if f > 0}
        return {name: round(some[name], 6) for name in sorted(some, key=lambda n: -some[n])}


def _rounded(array: np.ndarray) -> Any:
    """Nested lists for JSON; None where the rate is undefined (no known label)."""
    if array.ndim == 1:
        return [None if math.isnan(v) else round(float(v), 4) for v in array]
    return [_rounded(row) for row in array]
