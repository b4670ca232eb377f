"""The grid read as three zones (thesis 4.5.2, eq. 13): left, mid and right column means against a
threshold, and the side a detour takes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Greenlight:
    """Eq. 13: one of 2^3 combinations; True means an obstacle is detected in the zone."""

    left: bool
    mid: bool
    right: bool


def zone_columns(ranges: int) -> tuple[slice, slice, slice]:
    """Left, mid and right column slices: for R = 5 columns 0-1, 2 and 3-4 (thesis 4.5.2).

    An odd R has one mid column, an even R the two centre columns; the rest splits evenly.
    """
    if ranges < 3:
        raise ValueError(f"greenlight needs at least 3 ranges, got {ranges}")
    mid_width = 1 if ranges % 2 else 2
    side = (ranges - mid_width) // 2
    return slice(0, side), slice(side, side + mid_width), slice(side + mid_width, ranges)


def zone_means(grid: np.ndarray, rows: int | None = None) -> np.ndarray:
    """Mean probability of the left, mid and right zones over the nearest `rows` rows (all if None)."""
    near = grid[:rows] if rows else grid
    return np.array([near[:, cols].mean() for cols in zone_columns(grid.shape[1])])


def greenlight(grid: np.ndarray, threshold: float, rows: int | None = None) -> Greenlight:
    """The zone means against `threshold` (thesis 4.5.2, eq. 13)."""
    left, mid, right = (bool(m > threshold) for m in zone_means(grid, rows))
    return Greenlight(left, mid, right)


def side_sign(left: float, right: float, goal_bearing: float) -> float:
    """+1 (left) or -1 (right): the side with the lower obstacle weight; a tie goes towards the goal."""
    if math.isclose(left, right, abs_tol=1e-3):
        return 1.0 if goal_bearing >= 0 else -1.0
    return 1.0 if left < right else -1.0
