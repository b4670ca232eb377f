"""Versions 1 and 2 of thesis 4.5.3: on an obstacle in view, drive to an intermediary goal beside it
(eq. 14), then back to the primary goal; optionally checked against the occupancy map."""

from __future__ import annotations

import math

import numpy as np

from sim.control.motion import (
    Controller,
    Motion,
    Point,
    bearing,
    euclidean_distance,
    goal_reached,
    polar_goal,
)
from sim.control.occupancy import OccupancyMap
from sim.control.zones import greenlight, side_sign, zone_columns, zone_means
from sim.geometry import wrap_angle
from sim.types import Command, Pose2D

MEMORY_TURN = math.radians(15.0)  # step of the search for a free direction around remembered obstacles


class IntermediaryGoal(Controller):
    """Thesis 4.5.3 intermediary goal: on an obstacle, pick a goal beside it (eq. 14), drive there,
    then turn back to the primary goal and re-evaluate. Subclasses map the grid to a detour.

    A re-plan during a detour (the way to the intermediary goal is blocked too) keeps the detour's
    side: choosing afresh from each new view makes the robot dither left and right in front of it.
    Only a detour that would lead more than `max_detour` away from the goal direction switches side,
    once per detour: the camera sees 58 degrees, so a turn uncovers obstacles it could not see when it
    chose the side.

    With a `memory` (the occupancy map), the way to the goal or intermediary goal is also checked on
    the map: an obstacle that left the view still blocks, and an intermediary goal is put at the end
    of the first free direction beside it.
    """

    def __init__(self, motion: Motion, threshold: float, max_detour_deg: float,
                 memory: OccupancyMap | None = None) -> None:
        super().__init__(motion)
        self.threshold = threshold
        self.max_detour = math.radians(max_detour_deg)
        self.memory = memory
        self.subgoal: Point | None = None
        self.side = 0.0  # +1 left, -1 right: the side of the detour under way
        self.switched = False

    def reset(self) -> None:
        self.subgoal, self.side, self.switched = None, 0.0, False
        if self.memory is not None:
            self.memory.reset()

    def act(self, grid: np.ndarray | None, pose: Pose2D, goal: Point) -> Command:
        if self.memory is not None and grid is not None:
            self.memory.add(grid, pose)
        if self.subgoal is not None and goal_reached(pose, self.subgoal, self.motion.goal_tolerance):
            self.subgoal, self.side, self.switched = None, 0.0, False
        # The view only means something for the path once the robot faces where it is going.
        if (grid is not None and self.motion.facing(pose, self.subgoal or goal)
                and (self.subgoal is None or self.blocked(grid))):
            detour = self.detour(grid, bearing(pose, goal))
            if detour is not None:
                angle, distance = detour
                if self.subgoal is not None:
                    angle = math.copysign(abs(angle), self.side)
                if not self.switched and abs(wrap_angle(angle - bearing(pose, goal))) > self.max_detour:
                    angle, self.switched = -angle, self.subgoal is not None
                return self.turn_to(pose, angle, distance, math.copysign(1.0, angle))
        if self.memory is not None:
            remembered = self.remembered_detour(self.memory, pose, self.subgoal or goal)
            if remembered is not None:
                return remembered
        return self.motion.towards(pose, self.subgoal or goal, self.cruise(grid))

    def remembered_detour(self, memory: OccupancyMap, pose: Pose2D, target: Point) -> Command | None:
        """None while the way to `target` is free on the map; else a turn to an intermediary goal at the
        end of the first free direction beside it, on the detour's side (None if none is free: the grid
        in view decides then)."""
        to_target = bearing(pose, target)
        horizon = memory.params.horizon
        length = min(euclidean_distance((pose.x, pose.y), target), horizon)
        if not memory.blocked(pose, np.array([to_target]), length)[0]:
            return None
        angle = memory.free_direction(pose, to_target, horizon, self.side, MEMORY_TURN)
        if angle is None:
            return None
        side = self.side or math.copysign(1.0, wrap_angle(angle - to_target))
        return self.turn_to(pose, angle, horizon, side)

    def turn_to(self, pose: Pose2D, angle: float, distance: float, side: float) -> Command:
        """Set the intermediary goal `distance` m along `angle` (eq. 14), on `side`, and turn to it."""
        self.side = side
        self.subgoal = polar_goal(pose, angle, distance)
        return Command(0.0, math.copysign(self.motion.max_angular, wrap_angle(angle)))

    def blocked(self, grid: np.ndarray) -> bool:
        """Whether the way ahead to the current intermediary goal is no longer free."""
        raise NotImplementedError

    def detour(self, grid: np.ndarray, goal_bearing: float) -> tuple[float, float] | None:
        """(angle left-positive, distance) of a new intermediary goal, or None to keep going."""
        raise NotImplementedError

    def cruise(self, grid: np.ndarray | None) -> float | None:
        """Speed towards the target; None = the motion's cruise speed."""
        return None


class VersionOne(IntermediaryGoal):
    """Version 1: the reactions to the eight greenlight combinations listed in thesis 4.5.3."""

    def __init__(self, motion: Motion, threshold: float, max_detour_deg: float, side_threshold: float,
                 distance: float, small_deg: float, large_deg: float, around_deg: float,
                 memory: OccupancyMap | None = None) -> None:
        super().__init__(motion, threshold, max_detour_deg, memory)
        self.side_threshold = side_threshold
        self.distance = distance
        self.small, self.large, self.around = (math.radians(a) for a in (small_deg, large_deg, around_deg))

    def blocked(self, grid: np.ndarray) -> bool:
        return greenlight(grid, self.threshold).mid

    def detour(self, grid: np.ndarray, goal_bearing: float) -> tuple[float, float] | None:
        light = greenlight(grid, self.threshold)
        left, _, right = zone_means(grid)
        side = side_sign(left, right, goal_bearing)
        match (light.left, light.mid, light.right):
            case (False, False, False):
                return None
            case (False, False, True):
                angle = self.small
            case (False, True, True):
                angle = self.large
            case (True, False, False):
                angle = -self.small
            case (True, True, False):
                angle = -self.large
            case (True, False, True):
                # A gap in the middle: pass through only if the columns beside the mid are free.
                mid = zone_columns(grid.shape[1])[1]
                beside = grid[:, [mid.start - 1, mid.stop]].mean()
                if beside <= self.side_threshold:
                    return None
                angle = side * max(self.large, math.radians(45.0))
            case (False, True, False):
                angle = side * self.large
            case _:
                angle = side * self.around
        return angle, self.distance


class VersionTwo(IntermediaryGoal):
    """Version 2: a threshold on the nearest rows; when exceeded, slow down and let the column means
    choose the side, passing far beside the obstacle only if both outer ranges are free (Fig. 21)."""

    def __init__(self, motion: Motion, threshold: float, max_detour_deg: float, rows: int, slow_speed: float,
                 near: tuple[float, float], far: tuple[float, float], wall_deg: float,
                 memory: OccupancyMap | None = None) -> None:
        super().__init__(motion, threshold, max_detour_deg, memory)
        self.rows = rows
        self.slow_speed = slow_speed
        self.near = (math.radians(near[0]), near[1])
        self.far = (math.radians(far[0]), far[1])
        self.wall = math.radians(wall_deg)

    def exceeds(self, grid: np.ndarray, rows: int) -> bool:
        # Per column, so that an obstacle in one range is not diluted by the free ones.
        return bool(grid[:rows].mean(axis=0).max() > self.threshold)

    def blocked(self, grid: np.ndarray) -> bool:
        # On the way to an intermediary goal only an imminent obstacle (the nearer half) re-plans;
        # farther ones just slow the robot down, or it would re-plan at every step of a detour.
        return self.exceeds(grid, max(1, self.rows // 2))

    def detour(self, grid: np.ndarray, goal_bearing: float) -> tuple[float, float] | None:
        if not self.exceeds(grid, self.rows):
            return None
        weights = grid.mean(axis=0)
        left_cols, _, right_cols = zone_columns(grid.shape[1])
        side = side_sign(weights[left_cols].mean(), weights[right_cols].mean(), goal_bearing)
        if (weights > self.threshold).all():
            return side * self.wall, self.near[1]  # could be a wall: turn well away
        if weights[0] <= self.threshold and weights[-1] <= self.threshold:
            return side * self.far[0], self.far[1]
        return side * self.near[0], self.near[1]

    def cruise(self, grid: np.ndarray | None) -> float | None:
        return self.slow_speed if grid is not None and self.exceeds(grid, self.rows) else None
