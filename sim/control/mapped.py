"""Version 3 (ours, beyond the thesis): steering on the occupancy map instead of the current view."""

from __future__ import annotations

import math

import numpy as np

from sim.control.motion import Controller, Motion, Point, bearing, euclidean_distance, polar_goal
from sim.control.occupancy import OccupancyMap
from sim.geometry import wrap_angle
from sim.types import Command, Pose2D


class VersionThree(Controller):
    """Version 3 (ours, beyond the thesis): steer on the occupancy map instead of the current view.

    Versions 1 and 2 react to what the 58 deg camera sees now, so an obstacle being passed leaves the
    view long before the robot is clear of it, and turning back to the goal side-swipes it. Here every
    grid goes into the map, and the robot heads for the free direction nearest to the goal, searched
    first on the side of the detour under way so that it does not dither in front of an obstacle.
    It moves only once roughly facing that direction (MoveTowardsGoal), so it drives where it looks.

    The map's clearance is the least berth a path may keep. With the map's `berth` the robot keeps that
    much more where it costs at most `berth_detour_deg` of extra turn from the goal, as a costmap's
    inflation makes a planner pass wide where it can and close only where it must: the nearest free
    direction grazes the mapped obstacle, and the camera maps an obstacle's side a cell step or two off.
    """

    def __init__(self, motion: Motion, memory: OccupancyMap, slow_speed: float, turn_step_deg: float,
                 recovery_steps: int, progress: float, berth_detour_deg: float = 0.0) -> None:
        super().__init__(motion)
        self.memory = memory
        self.slow_speed = slow_speed
        self.turn_step = math.radians(turn_step_deg)
        self.recovery_steps = recovery_steps  # steps without `progress` m towards the goal: clear the map
        self.progress = progress
        self.berth_detour = math.radians(berth_detour_deg)  # the most extra turn the map's berth is worth
        self.reset()

    def reset(self) -> None:
        self.memory.reset()
        self.side = 0.0  # +1 left, -1 right of the goal direction: the detour under way; 0 none
        self.goal: Point | None = None
        self.best = math.inf  # nearest the robot has come to the goal since the last progress
        self.stalled = 0

    def recover_when_stuck(self, pose: Pose2D, goal: Point) -> None:
        """Clear the map when the goal has come no `progress` m closer for `recovery_steps` steps: false
        alarms can wall the robot in for good (as move_base's clear-costmap recovery, ROS navigation)."""
        distance = euclidean_distance((pose.x, pose.y), goal)
        if goal != self.goal or distance < self.best - self.progress:
            self.goal, self.best, self.stalled = goal, distance, 0
            return
        self.stalled += 1
        if self.stalled >= self.recovery_steps:
            self.memory.reset()
            self.side, self.best, self.stalled = 0.0, distance, 0

    def act(self, grid: np.ndarray | None, pose: Pose2D, goal: Point) -> Command:
        self.recover_when_stuck(pose, goal)
        if grid is not None:
            self.memory.add(grid, pose)
        to_goal = bearing(pose, goal)
        horizon = self.memory.params.horizon
        length = min(euclidean_distance((pose.x, pose.y), goal), horizon)
        angle = self.direction(pose, to_goal, length)
        if angle is None:  # hemmed in on the map: turn on and look
            return Command(0.0, (self.side or 1.0) * self.motion.max_angular)
        offset = wrap_angle(angle - to_goal)
        self.side = 0.0 if math.isclose(offset, 0.0, abs_tol=1e-9) else math.copysign(1.0, offset)
        ahead = self.memory.blocked(pose, np.array([0.0]), horizon)[0]
        return self.motion.towards(pose, polar_goal(pose, angle, length), self.slow_speed if ahead else None)

    def direction(self, pose: Pose2D, to_goal: float, length: float) -> float | None:
        """The free direction nearest to the goal, or the first that also keeps the map's `berth` more
        clearance when that turns at most `berth_detour` further; None when none is free."""
        least = self.memory.free_direction(pose, to_goal, length, self.side, self.turn_step)
        params = self.memory.params
        if least is None or params.berth <= 0.0:
            return least
        # A wider corridor holds the narrower, so a roomy direction is a free one.
        wide = self.memory.free_direction(pose, to_goal, length, self.side, self.turn_step,
                                          params.clearance + params.berth)
        if wide is None:
            return least
        extra = abs(wrap_angle(wide - to_goal)) - abs(wrap_angle(least - to_goal))
        return wide if extra <= self.berth_detour else least
