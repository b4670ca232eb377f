"""VisBug (LaValle 12.3): Bug2 boundary following with the grid as the visibility sensor."""

from __future__ import annotations

import math

import numpy as np

from sim.control.motion import Controller, Motion, Point, bearing, euclidean_distance
from sim.control.zones import side_sign, zone_columns
from sim.types import Command, Pose2D


class VisBug(Controller):
    """Bug2 with VisBug's shortcut (LaValle 12.3), the grid as the visibility sensor: go to the goal;
    on an obstacle ahead follow its boundary (turn away while blocked, arc back towards it while free)
    until the goal direction is visible and free and closer than the hit point, or the m-line is met."""

    def __init__(self, motion: Motion, threshold: float, rows: int, hug_rate: float,
                 m_line_tolerance: float, half_fov: float) -> None:
        super().__init__(motion)
        self.threshold = threshold
        self.rows = rows
        self.hug_rate = hug_rate
        self.m_line_tolerance = m_line_tolerance
        self.half_fov = half_fov
        self.reset()

    def reset(self) -> None:
        self.side = 0.0          # 0 = motion to goal; +1 = obstacle kept on the right (turning left)
        self.hit_distance = math.inf
        self.m_line: tuple[Point, Point] | None = None
        self.goal: Point | None = None

    def act(self, grid: np.ndarray | None, pose: Pose2D, goal: Point) -> Command:
        here = (pose.x, pose.y)
        if goal != self.goal:
            self.reset()
            self.goal, self.m_line = goal, (here, goal)
        to_goal = bearing(pose, goal)
        if self.side == 0.0:
            if grid is not None and self.motion.facing(pose, goal) and self.blocked(grid):
                weights = grid.mean(axis=0)
                left_cols, _, right_cols = zone_columns(grid.shape[1])
                self.side = side_sign(weights[left_cols].mean(), weights[right_cols].mean(), to_goal)
                self.hit_distance = euclidean_distance(here, goal)
            else:
                return self.motion.towards(pose, goal)
        if self.may_leave(grid, pose, goal, to_goal):
            self.side = 0.0
            return self.motion.towards(pose, goal)
        if grid is not None and self.blocked(grid):
            return Command(0.0, self.side * self.motion.max_angular)
        speed = min(self.motion.speed, self.motion.max_linear)
        return Command(speed, -self.side * min(self.hug_rate, self.motion.max_angular))

    def blocked(self, grid: np.ndarray, columns: slice = slice(None)) -> bool:
        return bool(grid[: self.rows, columns].mean(axis=0).max() > self.threshold)

    def may_leave(self, grid: np.ndarray | None, pose: Pose2D, goal: Point, to_goal: float) -> bool:
        here = (pose.x, pose.y)
        closer = euclidean_distance(here, goal) < self.hit_distance - self.motion.goal_tolerance
        if not closer:
            return False
        if grid is not None and abs(to_goal) < self.half_fov:
            # VisBug: the goal direction is in view; leave as soon as its column is free.
            ranges = grid.shape[1]
            column = int(np.clip((0.5 - to_goal / (2 * self.half_fov)) * ranges, 0, ranges - 1))
            return not self.blocked(grid, slice(column, column + 1))
        return self.m_line is not None and _distance_to_line(here, *self.m_line) < self.m_line_tolerance


def _distance_to_line(point: Point, start: Point, end: Point) -> float:
    """Distance from `point` to the infinite line through `start` and `end` (Bug2's m-line)."""
    (px, py), (ax, ay), (bx, by) = point, start, end
    length = math.hypot(bx - ax, by - ay)
    if length == 0.0:
        return math.hypot(px - ax, py - ay)
    return abs((bx - ax) * (ay - py) - (ax - px) * (by - ay)) / length
