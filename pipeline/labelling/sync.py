"""The per-bag time table (thesis 4.2.1): each anchor message (camera frame or scan) related to the
message of every other stream nearest in time, within a tolerance."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


def nearest_rows(reference: np.ndarray, stamps: np.ndarray, tolerance: float) -> np.ndarray:
    """Row of `stamps` (sorted) nearest to each `reference` stamp; -1 where none is within tolerance."""
    if len(stamps) == 0:
        return np.full(len(reference), -1, dtype=np.int64)
    after = np.minimum(np.searchsorted(stamps, reference), len(stamps) - 1)  # first at or after, clipped
    before = np.maximum(after - 1, 0)
    rows = np.where(np.abs(stamps[before] - reference) <= np.abs(stamps[after] - reference), before, after)
    return np.where(np.abs(stamps[rows] - reference) <= tolerance, rows, -1)


@dataclass(frozen=True)
class TimeTable:
    """The anchor messages kept (those with a message of every other stream within the tolerance): their
    stamps, and per stream (the anchor's own included) the row numbers into it, one per kept anchor.
    Plain arrays: a table per bag is built twice per bag, and a DataFrame's construction cost more than
    the labelling it serves."""

    stamps: np.ndarray  # (n,) float64, the kept anchors' stamps
    rows: dict[str, np.ndarray]  # stream -> (n,) int64 rows into that stream

    def __len__(self) -> int:
        return len(self.stamps)

    def __getitem__(self, stream: str) -> np.ndarray:
        return self.rows[stream]


def time_table(
    anchor: str, stamps: Mapping[str, np.ndarray], tolerance: float
) -> tuple[TimeTable, dict[str, int]]:
    """Rows: the `anchor` stream's messages that have a message of every other stream within
    `tolerance` seconds, with the anchor stamp and the row number into each stream.

    Also returns how many anchor rows lacked each stream (`no_<stream>`; a row lacking two
    streams counts under both, so the total dropped is `len(stamps[anchor]) - len(table)`).
    """
    anchor_stamps = np.asarray(stamps[anchor], dtype=np.float64)
    columns = {anchor: np.arange(len(anchor_stamps))}
    dropped: dict[str, int] = {}
    keep = np.ones(len(anchor_stamps), dtype=bool)
    for name, other in stamps.items():
        if name != anchor:
            columns[name] = nearest_rows(anchor_stamps, np.asarray(other, dtype=np.float64), tolerance)
            dropped[f"no_{name}"] = int((columns[name] < 0).sum())
            keep &= columns[name] >= 0
    return TimeTable(anchor_stamps[keep], {name: rows[keep] for name, rows in columns.items()}), dropped
