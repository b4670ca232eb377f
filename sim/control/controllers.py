"""Avoidance controllers of thesis 4.5 as pure decision logic: a (P, R) obstacle grid, the odometry
pose and the goal in, a velocity command out (no simulator, no laser).

Grid layout, as in the dataset: `grid[k, r]` is the obstacle probability at distance `d_k` ahead
(row 0 nearest) in range `r` (column 0 leftmost). `None` means the controller is blind.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.control.occupancy import GridLayout, MapParams, OccupancyMap
from sim.geometry import TWO_PI, theta_alt, to_world, wrap_angle
from sim.types import Pose2D

Point = tuple[float, float]


@dataclass(frozen=True)
class Command:
    """Velocities for the differential drive: m/s forward, rad/s counter-clockwise."""

    linear: float
    angular: float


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
        angular = float(np.clip(self.gain * error, -self.max_angular, self.max_angular))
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
        looking = grid is not None and self.motion.facing(pose, self.subgoal or goal)
        if looking and (self.subgoal is None or self.blocked(grid)):
            detour = self.detour(grid, bearing(pose, goal))
            if detour is not None:
                angle, distance = detour
                if self.subgoal is not None:
                    angle = math.copysign(abs(angle), self.side)
                if not self.switched and abs(wrap_angle(angle - bearing(pose, goal))) > self.max_detour:
                    angle, self.switched = -angle, self.subgoal is not None
                return self.turn_to(pose, angle, distance, math.copysign(1.0, angle))
        if self.memory is not None:
            remembered = self.remembered_detour(pose, self.subgoal or goal)
            if remembered is not None:
                return remembered
        return self.motion.towards(pose, self.subgoal or goal, self.cruise(grid))

    def remembered_detour(self, pose: Pose2D, target: Point) -> Command | None:
        """None while the way to `target` is free on the map; else a turn to an intermediary goal at the
        end of the first free direction beside it, on the detour's side (None if none is free: the grid
        in view decides then)."""
        to_target = bearing(pose, target)
        horizon = self.memory.params.horizon
        length = min(euclidean_distance((pose.x, pose.y), target), horizon)
        if not self.memory.blocked(pose, np.array([to_target]), length)[0]:
            return None
        angle = self.memory.free_direction(pose, to_target, horizon, self.side, MEMORY_TURN)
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


def side_sign(left: float, right: float, goal_bearing: float) -> float:
    """+1 (left) or -1 (right): the side with the lower obstacle weight; a tie goes towards the goal."""
    if math.isclose(left, right, abs_tol=1e-3):
        return 1.0 if goal_bearing >= 0 else -1.0
    return 1.0 if left < right else -1.0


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


class VersionThree(Controller):
    """Version 3 (ours, beyond the thesis): steer on the occupancy map instead of the current view.

    Versions 1 and 2 react to what the 58 deg camera sees now, so an obstacle being passed leaves the
    view long before the robot is clear of it, and turning back to the goal side-swipes it. Here every
    grid goes into the map, and the robot heads for the free direction nearest to the goal, searched
    first on the side of the detour under way so that it does not dither in front of an obstacle.
    It moves only once roughly facing that direction (MoveTowardsGoal), so it drives where it looks.
    """

    def __init__(self, motion: Motion, memory: OccupancyMap, slow_speed: float, turn_step_deg: float,
                 recovery_steps: int, progress: float) -> None:
        super().__init__(motion)
        self.memory = memory
        self.slow_speed = slow_speed
        self.turn_step = math.radians(turn_step_deg)
        self.recovery_steps = recovery_steps  # steps without `progress` m towards the goal: clear the map
        self.progress = progress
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
        angle = self.memory.free_direction(pose, to_goal, length, self.side, self.turn_step)
        if angle is None:  # hemmed in on the map: turn on and look
            return Command(0.0, (self.side or 1.0) * self.motion.max_angular)
        offset = wrap_angle(angle - to_goal)
        self.side = 0.0 if math.isclose(offset, 0.0, abs_tol=1e-9) else math.copysign(1.0, offset)
        ahead = self.memory.blocked(pose, np.array([0.0]), horizon)[0]
        return self.motion.towards(pose, polar_goal(pose, angle, length), self.slow_speed if ahead else None)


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


def make_memory(params: Mapping[str, Any] | None, layout: GridLayout) -> OccupancyMap | None:
    """The `memory` block of a controller config as an occupancy map; None when absent or disabled."""
    if not params or not params.get("enabled", True):
        return None
    return OccupancyMap(layout, MapParams.from_dict(params))


def make_controller(params: Mapping[str, Any], max_linear: float, max_angular: float,
                    half_fov: float, layout: GridLayout) -> Controller:
    """The controller named by `params["name"]` (the `controller` config group), or `blind`;
    `layout` places the grid's cells for the obstacle memory."""
    motion = Motion(
        speed=float(params["speed"]), gain=float(params["gain"]),
        heading_gate=math.radians(float(params["heading_gate_deg"])),
        max_linear=max_linear, max_angular=max_angular, goal_tolerance=float(params["goal_tolerance"]),
    )
    name = params["name"]
    if name == "blind":
        return Blind(motion)
    if name == "v1":
        return VersionOne(motion, float(params["threshold"]), float(params["max_detour_deg"]),
                          float(params["side_threshold"]),
                          float(params["distance"]), float(params["small_deg"]), float(params["large_deg"]),
                          float(params["around_deg"]),
                          make_memory(params.get("memory"), layout))
    if name == "v2":
        return VersionTwo(motion, float(params["threshold"]), float(params["max_detour_deg"]),
                          int(params["rows"]), float(params["slow_speed"]), tuple(params["near"]),
                          tuple(params["far"]), float(params["wall_deg"]),
                          make_memory(params.get("memory"), layout))
    if name == "v3":
        memory = make_memory(params["memory"], layout)
        if memory is None:
            raise ValueError("controller v3 steers on its map: controller.memory.enabled must be true")
        return VersionThree(motion, memory, float(params["slow_speed"]), float(params["turn_step_deg"]),
                            int(params["recovery_steps"]), float(params["progress"]))
    if name == "visbug":
        return VisBug(motion, float(params["threshold"]), int(params["rows"]), float(params["hug_rate"]),
                      float(params["m_line_tolerance"]), half_fov)
    raise ValueError(f"unknown controller {name!r}; expected v1, v2, v3, visbug or blind")
