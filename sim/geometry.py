"""Pure planar geometry of thesis 4.1.4-4.1.5: eq. (4) to world, conditions (1)-(3), theta_alt (5)-(7).

No PyBullet here: everything works on numbers and numpy arrays, so it is unit-testable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import overload

import numpy as np

from sim.types import Pose2D

TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(angle: float) -> float: ...
@overload
def wrap_angle(angle: np.ndarray) -> np.ndarray: ...
def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Map an angle (or an array of them) to [-pi, pi)."""
    return (angle + math.pi) % TWO_PI - math.pi


def to_world(point: tuple[float, float], pose: Pose2D) -> tuple[float, float]:
    """Eq. (4): a point in the robot frame (x forward, y left) to the frame `pose` lives in.

    The thesis writes the row vector P_s times [[cos, -sin], [sin, cos]], which taken literally
    rotates by -alpha; the intended (and implemented) map is the column form R(alpha) @ P_s + P_r.
    """
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    x, y = point
    return (c * x - s * y + pose.x, s * x + c * y + pose.y)


def to_robot(point: tuple[float, float], pose: Pose2D) -> tuple[float, float]:
    """Inverse of eq. (4): a point in the pose's frame to the robot frame of `pose`."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx, dy = point[0] - pose.x, point[1] - pose.y
    return (c * dx + s * dy, -s * dx + c * dy)


def beam_points(ranges: np.ndarray, angles: np.ndarray, range_min: float = 0.0,
                range_max: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """Beam end points (x forward, y left) of the returns, `angles` in that frame; beams without a
    return (inf, NaN) or outside [range_min, range_max] (invalid readings, REP 117) are dropped."""
    ranges = np.asarray(ranges, dtype=np.float64)  # compared in float64: float32 would round the bounds
    hit = np.isfinite(ranges) & (ranges >= range_min) & (ranges <= range_max)
    r, a = ranges[hit], angles[hit]
    return r * np.cos(a), r * np.sin(a)


def corridor_length(x: np.ndarray, y: np.ndarray, width: float) -> float:
    """Distance ahead to the first beam point inside the straight corridor |y| < width / 2 (inf if none)."""
    inside = (np.abs(y) < width / 2) & (x > 0.0)
    return float(x[inside].min()) if inside.any() else math.inf


def corridor_lengths(x: np.ndarray, y: np.ndarray, width: float, headings: np.ndarray) -> np.ndarray:
    """`corridor_length` for corridors turned by each of `headings` (rad), in one vectorized pass."""
    c, s = np.cos(headings)[:, None], np.sin(headings)[:, None]
    fwd, lat = c * x + s * y, -s * x + c * y
    inside = (np.abs(lat) < width / 2) & (fwd > 0.0)
    return np.where(inside, fwd, np.inf).min(axis=1, initial=np.inf)


def safe_passage(x: np.ndarray, y: np.ndarray, width: float, length: float) -> bool:
    """Condition (3): the corridor of width D_s is free of beam points up to `length` ahead.

    The thesis states D_s / 2 < sin(alpha) * L for all beams, which read literally forbids the
    obstacle itself (it lies on the axis). We apply it only to beam points closer than `length`:
    every point with |lateral| < D_s / 2 must be farther forward than `length`.
    """
    return corridor_length(x, y, width) > length


@dataclass(frozen=True)
class Goal:
    """Distances along the robot's x axis (L_0): P_s where recording starts, P_g where it ends."""

    start: float
    goal: float


L0_TOLERANCE = 0.05  # m: beam points this close before L_0 belong to the obstacle itself (noise, curvature)


def passage_length(p_g: float, l0: float, passage_width: float) -> float:
    """How far condition (3) must hold: to P_g + D_s / 2 (the robot's front at P_g plus half the
    margin r), but short of the obstacle at L_0, which is expected there when safe_d < D_s / 2."""
    return min(p_g + passage_width / 2, l0 - L0_TOLERANCE)


def axis_goal(l0: float, distance: float, safe_d: float) -> Goal | None:
    """Conditions (1)-(2), on L_0 alone: a goal P_g = L_0 - safe_d with P_s = P_g - D ahead, or None."""
    if not math.isfinite(l0):
        return None  # no return on L_0: nothing to record towards
    p_s = l0 - safe_d - distance  # condition (1): P_s > 0
    p_g = l0 - safe_d  # condition (2): P_g + safe_d > D
    if p_s <= 0.0 or p_g + safe_d <= distance:
        return None
    return Goal(start=p_s, goal=p_g)


def find_goal(
    l0: float, x: np.ndarray, y: np.ndarray, distance: float, safe_d: float, passage_width: float
) -> Goal | None:
    """Conditions (1)-(3) on one scan: `axis_goal` where its corridor is free, or None."""
    goal = axis_goal(l0, distance, safe_d)
    if goal is None or not safe_passage(x, y, passage_width, passage_length(goal.goal, l0, passage_width)):
        return None
    return goal


def theta_alt(theta: float) -> float:
    """Eq. (5): yaw from [-pi, pi] to (0, 2 pi], so a turn sees at most one flip."""
    return TWO_PI + theta if theta <= 0.0 else theta


def turn_error(theta: float, theta_start: float, theta_goal: float) -> float:
    """Eq. (6)/(7): remaining rotation (rad, counter-clockwise positive) of a turn in theta_alt space.

    `theta_start` = theta_alt(yaw at the start), `theta_goal` = theta_start + turn (may leave
    [0, 2 pi), e.g. 5 pi / 2). Eq. (7) adds 2 pi once theta_alt has flipped past 2 pi; it does not
    say how to tell a flip from a small move backwards, nor covers clockwise turns through 0. We
    take the copy of theta_alt (-2 pi, 0, +2 pi) nearest the middle of the turn, which is eq. (6)
    before the flip and eq. (7)'s lower case after it, for any turn up to pi either way.
    """
    alt = theta_alt(wrap_angle(theta))
    middle = (theta_start + theta_goal) / 2
    unwrapped = alt + TWO_PI * round((middle - alt) / TWO_PI)
    return theta_goal - unwrapped
