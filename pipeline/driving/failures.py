"""Why a drive episode failed, one class per failed episode: a collision head on or a side swipe, a
camera collision that was a perception miss (`misjudged`), or a timeout (stuck, or only slow).

A collision is classed by where it touched the robot, relative to its direction of travel; a camera
collision is `misjudged` instead when, at the control step that drove into it, the laser oracle's grid
had an obstacle in the near rows of the range towards the touched point while the camera's grid read
free there: the controller was told the way was clear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.grid import LabelGrid
from sim.rollout.episode import EpisodeResult

CLASSES = ("head_on", "side_swipe", "misjudged", "timeout")


@dataclass(frozen=True)
class FailureSettings:
    """`drive.failures`: the bounds between the classes."""

    head_on_deg: float  # contact within this angle of the direction of travel: head on
    near_m: float  # grid rows at distances up to this are the near rows
    free_below: float  # a camera probability below this reads free
    stuck_window_s: float  # a timed-out robot is stuck when in its last `stuck_window_s`...
    stuck_progress_m: float  # ...it got less than this far


@dataclass(frozen=True)
class Failure:
    """One failed episode: its class, when and where the robot was (world frame, true pose)."""

    kind: str  # one of CLASSES
    time_s: float
    x: float
    y: float
    bearing_deg: float | None = None  # collisions: the touched point from the direction of travel
    touched: str = ""  # collisions: the obstacle's shape and height, or "wall"
    stuck: bool | None = None  # timeouts


def classify(result: EpisodeResult, settings: FailureSettings, control_dt: float,
             grids: tuple[np.ndarray, np.ndarray] | None = None, grid: LabelGrid | None = None
             ) -> Failure | None:
    """The failure of an episode (None when it succeeded). `grids` is the camera arm's (camera, laser
    oracle) pair at the first collision, on `grid`'s cells; without it no collision is `misjudged`."""
    if result.success:
        return None
    contact = result.contact
    if contact is not None:
        bearing = contact.bearing
        kind = "head_on" if abs(math.degrees(bearing)) <= settings.head_on_deg else "side_swipe"
        if grids is not None and grid is not None and _perception_miss(*grids, grid, bearing, settings):
            kind = "misjudged"
        x, y, _ = contact.pose
        return Failure(kind, contact.time_s, x, y, bearing_deg=round(math.degrees(bearing), 1),
                       touched=contact.touched)
    if not result.trajectory:
        raise ValueError("a failed episode without a contact needs its trajectory to judge the timeout")
    x, y, _ = result.trajectory[-1]
    window = max(1, round(settings.stuck_window_s / control_dt))
    wx, wy, _ = result.trajectory[max(0, len(result.trajectory) - 1 - window)]
    stuck = math.hypot(x - wx, y - wy) < settings.stuck_progress_m
    return Failure("timeout", result.time_s, x, y, stuck=stuck)


def _perception_miss(camera: np.ndarray, oracle: np.ndarray, grid: LabelGrid, bearing: float,
                     settings: FailureSettings) -> bool:
    """The oracle saw an obstacle in the near rows of the range towards `bearing` (clipped to the span)
    and the camera read every one of those cells free."""
    near = grid.distances <= settings.near_m
    edges = grid.range_edges
    column = int(grid.columns(np.array([np.clip(bearing, edges[-1], edges[0])]))[0])
    return bool(oracle[near, column].max(initial=0.0) > 0.5
                and camera[near, column].max(initial=0.0) < settings.free_below)
