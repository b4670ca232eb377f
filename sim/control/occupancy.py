"""An occupancy map in the odometry frame, built from the (P, R) obstacle grids of the camera or the
laser oracle, so that an obstacle that left the 58 deg view still blocks the way, and a false alarm
the camera later sees free stops blocking it.

Where a grid cell points (`sim.grid.LabelGrid.tips`): `grid[k, r]` is 1 when an obstacle lies within
the eq. 9 threshold of the virtual pose d_k ahead, in range r. Going down a column, the first row k that
rises places the obstacle at the far tip of that row's sector (d_k ahead, then the threshold along the
range's bearing): the sector of row k - 1, 0.2 m behind, was still free. The tips of the rows before it
are seen free. Rows after it lie behind the obstacle and say nothing new. A row where every range
rises at once, after an earlier row already rose, says that the way ahead is blocked from there on (the
robot would stand in the obstacle): with `skip_blocked_row` it places nothing, or a thin post would grow
a wall behind it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.grid import LabelGrid
from sim.typed import build_dataclass
from sim.types import Pose2D

CAMERA_MARGIN = "camera_margin"  # the memory block's key of the clearance added for camera grids
CAMERA_BERTH = "camera_berth"  # ... and of the berth added for them


@dataclass(frozen=True)
class MapParams:
    """Log-odds occupancy: a cell is occupied above `occupied`; one `hit` per rising row, one `miss` per
    tip seen below `free_level`; clamped to `bounds` so that either can be undone in a few views."""

    threshold: float           # a row above it rises: the obstacle's tip
    free_level: float          # a tip below it is seen free
    rows: tuple[int, int]      # [first, stop) rows used: farther ones see the arena walls
    cell: float                # m
    extent: float              # m, side of the square map around the odometry origin
    hit: float
    miss: float
    occupied: float
    bounds: tuple[float, float]
    clearance: float           # m either side of a path: the robot's radius plus the tips' error
    berth: float               # m more that a path keeps where the controller's detour allows (v3)
    horizon: float             # m of path checked ahead
    skip_blocked_row: bool     # every range rising at once after an earlier row rose places nothing

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any]) -> MapParams:
        """From a controller's `memory` block; its `enabled` switch belongs to the controller, and its
        `camera_margin` and `camera_berth` to whoever feeds the map camera grids (`for_camera`)."""
        return build_dataclass(cls, cfg, frozenset({"enabled", CAMERA_MARGIN, CAMERA_BERTH}))


class OccupancyMap:
    """Log-odds cells in the odometry frame, updated from each grid at the pose it was seen from."""

    def __init__(self, layout: LabelGrid, params: MapParams) -> None:
        self.params = params
        self.rows = slice(*params.rows)
        tip_x, tip_y = layout.tips()
        self.tip_x, self.tip_y = tip_x[self.rows], tip_y[self.rows]
        self.size = math.ceil(params.extent / params.cell)
        self.log_odds = np.zeros((self.size, self.size), np.float32)
        self._occupied: np.ndarray | None = None
        # Cells [i0, i1) x [j0, j1) hold every one an `add` changed since the reset: the others keep the
        # value of none seen, so `occupied` looks inside alone, and `add` clips only the cells it changed
        # once the first add clipped them all. The same numbers as a pass over the whole map, at a tenth.
        self._box: tuple[int, int, int, int] | None = None
        self._clipped = False

    def reset(self) -> None:
        self.log_odds[:] = 0.0
        self._occupied = None
        self._box, self._clipped = None, False

    def add(self, grid: np.ndarray, pose: Pose2D) -> None:
        near = grid[self.rows]
        rising = near > self.params.threshold
        first = np.where(rising.any(axis=0), rising.argmax(axis=0), len(near))
        row = np.arange(len(near))[:, None]
        hit = row == first[None, :]
        blocked = rising.all(axis=1)
        if self.params.skip_blocked_row and blocked.any() and first.min() < blocked.argmax():
            # Every range rising at one row after an earlier row showed the obstacle: the way ahead is
            # blocked there (as the laser oracle marks it), no sighting in each range; their tips lie
            # up to a metre past and beside the obstacle's front.
            hit[blocked.argmax()] = False
        miss = (row < first[None, :]) & (near < self.params.free_level)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        x = pose.x + c * self.tip_x - s * self.tip_y
        y = pose.y + s * self.tip_x + c * self.tip_y
        changed = []
        for cells, change in ((miss, -self.params.miss), (hit, self.params.hit)):
            i, j = self._index(x[cells], y[cells])
            np.add.at(self.log_odds, (i, j), change)
            changed.append((i, j))
        i, j = (np.concatenate(index) for index in zip(*changed, strict=True))
        low, high = self.params.bounds
        if not self._clipped:  # the first add since the reset: every cell, as bounds may exclude 0
            np.clip(self.log_odds, low, high, out=self.log_odds)
            self._clipped = True
        else:  # the others were clipped before and left unchanged since
            self.log_odds[i, j] = np.clip(self.log_odds[i, j], low, high)
        if len(i):
            box = (int(i.min()), int(i.max()) + 1, int(j.min()), int(j.max()) + 1)
            if self._box is not None:
                i0, i1, j0, j1 = self._box
                box = (min(i0, box[0]), max(i1, box[1]), min(j0, box[2]), max(j1, box[3]))
            self._box = box
        self._occupied = None

    def _index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices of the points inside the map (the others are dropped)."""
        half = self.size / 2
        i = np.floor(x / self.params.cell + half).astype(np.int64)
        j = np.floor(y / self.params.cell + half).astype(np.int64)
        inside = (i >= 0) & (i < self.size) & (j >= 0) & (j < self.size)
        return i[inside], j[inside]

    def occupied(self) -> np.ndarray:
        """(N, 2) odometry-frame centres of the occupied cells."""
        if self._occupied is None:
            low, high = self.params.bounds
            unseen = np.float32(min(max(0.0, low), high) if self._clipped else 0.0)  # a cell no add changed
            i0, i1, j0, j1 = self._box or (0, 0, 0, 0)
            if unseen > self.params.occupied:  # those cells count too: the whole map
                i0, i1, j0, j1 = 0, self.size, 0, self.size
            i, j = np.nonzero(self.log_odds[i0:i1, j0:j1] > self.params.occupied)
            i, j = i + i0, j + j0  # row-major in the box is row-major in the map: the same order
            half = self.size / 2
            self._occupied = np.stack([(i - half + 0.5), (j - half + 0.5)], axis=1) * self.params.cell
        return self._occupied

    def blocked(self, pose: Pose2D, angles: np.ndarray, length: float, clearance: float | None = None
                ) -> np.ndarray:
        """Per direction (rad from the heading, left positive): whether an occupied cell lies within
        `clearance` (the params' when None) of the straight path `length` m long from the robot along it."""
        clearance = self.params.clearance if clearance is None else clearance
        points = self.occupied()
        if not len(points):
            return np.zeros(len(angles), bool)
        dx, dy = points[:, 0] - pose.x, points[:, 1] - pose.y
        heading = pose.yaw + np.asarray(angles)[:, None]
        c, s = np.cos(heading), np.sin(heading)
        along, across = dx * c + dy * s, dy * c - dx * s
        inside = (along > 0) & (along < length) & (np.abs(across) < clearance)
        return np.asarray(inside.any(axis=1))  # an array: `angles` is 1-D (the stubs allow a scalar)

    def free_direction(self, pose: Pose2D, target_bearing: float, length: float, side: float,
                       step: float, clearance: float | None = None) -> float | None:
        """The direction (rad from the heading) nearest to `target_bearing` whose path of `length` m is
        free at `clearance` (the params' when None), in the order of `search_order`; None when none is."""
        angles = search_order(target_bearing, side, step)
        free = ~self.blocked(pose, angles, length, clearance)
        return float(angles[free.argmax()]) if free.any() else None


def search_order(target_bearing: float, side: float, step: float) -> np.ndarray:
    """Directions (rad) from `target_bearing` outwards in `step`s, first on `side` (+1 left, -1 right, 0
    both alternately) up to half a turn, then on the other side."""
    turns = np.arange(1, int(math.pi / step) + 1) * step
    if side == 0.0:
        offsets = np.concatenate([[0.0], np.stack([turns, -turns], axis=1).ravel()])
    else:
        offsets = np.concatenate([[0.0], side * turns, -side * turns])
    return target_bearing + offsets
