"""The per-bag time table (thesis 4.2.1): each anchor message (camera frame or scan) related to the
message of every other stream nearest in time, within a tolerance."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd


def nearest_rows(reference: np.ndarray, stamps: np.ndarray, tolerance: float) -> np.ndarray:
    """Row of `stamps` (sorted) nearest to each `reference` stamp; -1 where none is within tolerance."""
    if len(stamps) == 0:
        return np.full(len(reference), -1, dtype=np.int64)
    after = np.minimum(np.searchsorted(stamps, reference), len(stamps) - 1)  # first at or after, clipped
    before = np.maximum(after - 1, 0)
    rows = np.where(np.abs(stamps[before] - reference) <= np.abs(stamps[after] - reference), before, after)
    return np.where(np.abs(stamps[rows] - reference) <= tolerance, rows, -1)


def time_table(
    anchor: str, stamps: Mapping[str, np.ndarray], tolerance: float
) -> tuple[pd.DataFrame, dict[str, int]]:
    """Rows: the `anchor` stream's messages that have a message of every other stream within
    `tolerance` seconds; index: the anchor stamp; columns: row numbers into each stream.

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
    table = pd.DataFrame({name: rows[keep] for name, rows in columns.items()},
                         index=pd.Index(anchor_stamps[keep], name="stamp"))
    return table, dropped
