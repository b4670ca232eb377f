"""What every avoidance controller shares (thesis 4.5.1): eq. 11-12 and 14 on poses, the motion towards a
point, and the `Controller` base with the blind lower bound.

Grid layout, as in the dataset: `grid[k, r]` is the obstacle probability at distance `d_k` ahead
(row 0 nearest) in range `r` (column 0 leftmost). `None` means the controller is blind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.geometry import TWO_PI, theta_alt, to_world
from sim.types import Command, Pose2D

Point = tuple[float, float]


def angular_velocity(theta_alt_: float, atan2_alt: float) -> float:
    """Eq. 11: the signed turn (rad, counter-clockwise positive) from heading `theta_alt_` to the
    direction `atan2_alt`, both on the 0..2pi mapping; the short way round, in [-pi, pi]."""
    difference = atan2_alt - theta_alt_
    if difference < -math.pi:
        return atan2_alt + TWO_PI - theta_alt_
    if difference > math.pi:
        return atan2_alt - TWO_PI - theta_alt_
    return difference


def euclidean_distance(a: Point, b: Point) -> float:
    """Eq. 12."""
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2)


def bearing(pose: Pose2D, goal: Point) -> float:
    """Eq. 11: the signed turn (rad, counter-clockwise positive) from the heading towards `goal`,
    computed on the 0..2pi mapping of atan2 and theta."""
    return angular_velocity(theta_alt(pose.yaw), theta_alt(math.atan2(goal[1] - pose.y, goal[0] - pose.x)))


def goal_reached(pose: Pose2D, goal: Point, tolerance: float) -> bool:
    """Eq. 12 with a threshold: close enough to count as reached, so drift cannot make it overshoot."""
    return euclidean_distance((pose.x, pose.y), goal) <= tolerance


def polar_goal(pose: Pose2D, angle: float, distance: float) -> Point:
    """Eq. 14: the world point `distance` ahead of the robot turned by `angle` (left positive)."""
    x, y = to_world((distance * math.cos(angle), distance * math.sin(angle)), pose)
    return float(x), float(y)


@dataclass(frozen=True)
class Motion:
    """How to drive towards a point: cruise speed, eq. 11 gain, rotate-in-place gate, limits."""

    speed: float
    gain: float
    heading_gate: float
    max_linear: float
    max_angular: float
    goal_tolerance: float

    def towards(self, pose: Pose2D, goal: Point, speed: float | None = None) -> Command:
        """MoveTowardsGoal: turn by eq. 11; move only once roughly facing the goal, because the
        camera sees only ahead and a turn in place cannot hit anything."""
        error = bearing(pose, goal)
        angular = max(-self.max_angular, min(self.max_angular, self.gain * error))  # np.clip: 15 us a float
        cruise = min(self.speed if speed is None else speed, self.max_linear)
        linear = cruise * max(0.0, 1.0 - abs(error) / self.heading_gate)
        return Command(linear, angular)

    def facing(self, pose: Pose2D, goal: Point) -> bool:
        return abs(bearing(pose, goal)) < self.heading_gate


class Controller:
    """Base: drives to the goal; subclasses decide detours from the grid. `reset()` per episode."""

    def __init__(self, motion: Motion) -> None:
        self.motion = motion

    def reset(self) -> None:
        """Forget the state of the previous episode."""

    def act(self, grid: np.ndarray | None, pose: Pose2D, goal: Point) -> Command:
        raise NotImplementedError


class Blind(Controller):
    """The lower bound: straight to the goal, ignoring any grid."""

    def act(self, grid: np.ndarray | None, pose: Pose2D, goal: Point) -> Command:
        return self.motion.towards(pose, goal)
