"""Avoidance controllers of thesis 4.5 as pure decision logic: a (P, R) obstacle grid, the odometry
pose and the goal in, a velocity command out (no simulator, no laser).

Grid layout, as in the dataset: `grid[k, r]` is the obstacle probability at distance `d_k` ahead
(row 0 nearest) in range `r` (column 0 leftmost). `None` means the controller is blind.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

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


@dataclass(frozen=True)
class GridLayout:
    """Where the cells of a (P, R) grid lie: `distances` d_k ahead (m), `bearings` each range's centre
    (rad, left positive, column 0 leftmost), `reach` the eq. 9 threshold (a cell is 1 when a return lies
    within `reach` of the virtual pose d_k, in that range)."""

    distances: np.ndarray
    bearings: np.ndarray
    reach: float

    @classmethod
    def from_edges(cls, distances: np.ndarray, range_edges: np.ndarray, reach: float) -> GridLayout:
        edges = np.asarray(range_edges, dtype=np.float64)
        return cls(np.asarray(distances, dtype=np.float64), (edges[:-1] + edges[1:]) / 2, float(reach))


MEMORY_TURN = math.radians(15.0)  # step of the search for a free direction around remembered obstacles


class ObstacleMemory:
    """Obstacles seen in the grid, kept as points in the odometry frame for the last `steps` grids.

    The camera sees 58 deg and no floor nearer than ~1 m, so an obstacle being passed leaves the view
    long before the robot is clear of it; turning back to the goal then drives into its corner. Each
    column's nearest row above `threshold` among `rows` (first, stop) marks one point: where the
    obstacle first comes within reach, the virtual pose d_k plus `reach` along the range's bearing.
    The nearest rows are left out: their cells lie where the camera cannot see (AUC ~0.5 while driving).
    """

    def __init__(self, layout: GridLayout, threshold: float, rows: tuple[int, int], steps: int,
                 clearance: float, horizon: float) -> None:
        self.layout = layout
        self.threshold = threshold
        self.rows = slice(*rows)
        self.clearance = clearance  # m either side of the robot's path: its radius plus the points' error
        self.horizon = horizon      # m of path checked ahead
        self.points: deque[np.ndarray] = deque(maxlen=steps)

    def reset(self) -> None:
        self.points.clear()

    def add(self, grid: np.ndarray, pose: Pose2D) -> None:
        near = grid[self.rows] > self.threshold
        columns = np.flatnonzero(near.any(axis=0))
        first = near[:, columns].argmax(axis=0) + self.rows.start
        angles = self.layout.bearings[columns]
        x = self.layout.distances[first] + self.layout.reach * np.cos(angles)
        y = self.layout.reach * np.sin(angles)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        self.points.append(np.stack([pose.x + c * x - s * y, pose.y + s * x + c * y], axis=1))

    def blockers(self, pose: Pose2D, angle: float, length: float) -> np.ndarray:
        """Signed lateral offsets (left positive) of the points in the robot's path `length` m along
        `angle` (rad from the heading, left positive)."""
        if not self.points:
            return np.zeros(0)
        points = np.concatenate(self.points)
        dx, dy = points[:, 0] - pose.x, points[:, 1] - pose.y
        c, s = math.cos(pose.yaw + angle), math.sin(pose.yaw + angle)
        along, across = dx * c + dy * s, dy * c - dx * s
        return across[(along > 0) & (along < length) & (np.abs(across) < self.clearance)]

    def detour(self, pose: Pose2D, target: Point, side: float) -> tuple[float, float] | None:
        """None while the way to `target` is free of remembered obstacles; else (direction in rad from
        the heading, side): the first free direction turning away from them in MEMORY_TURN steps, towards
        `side` if they lie across the path. None too when no direction within 180 deg is free: the
        memory cannot tell a way out then, the grid in view decides."""
        to_target = bearing(pose, target)
        length = min(euclidean_distance((pose.x, pose.y), target), self.horizon)
        ahead = self.blockers(pose, to_target, length)
        if not len(ahead):
            return None
        if abs(ahead.mean()) > 0.5 * self.clearance:
            side = -math.copysign(1.0, ahead.mean())
        for step in range(1, 13):
            angle = to_target + side * step * MEMORY_TURN
            if not len(self.blockers(pose, angle, self.horizon)):
                return angle, side
        return None


class IntermediaryGoal(Controller):
    """Thesis 4.5.3 intermediary goal: on an obstacle, pick a goal beside it (eq. 14), drive there,
    then turn back to the primary goal and re-evaluate. Subclasses map the grid to a detour.

    A re-plan during a detour (the way to the intermediary goal is blocked too) keeps the detour's
    side: choosing afresh from each new view makes the robot dither left and right in front of it.
    Only a detour that would lead more than `max_detour` away from the goal direction switches side,
    once per detour: the camera sees 58 degrees, so a turn uncovers obstacles it could not see when it
    chose the side.

    With a `memory`, the way to the goal or intermediary goal is also checked against the obstacles
    seen recently: one that left the view still blocks, and an intermediary goal is put at the end of
    the first free direction beside it.
    """

    def __init__(self, motion: Motion, threshold: float, max_detour_deg: float,
                 memory: ObstacleMemory | None = None) -> None:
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
            remembered = self.memory.detour(pose, self.subgoal or goal, self.side or 1.0)
            if remembered is not None:
                return self.turn_to(pose, remembered[0], self.memory.horizon, remembered[1])
        return self.motion.towards(pose, self.subgoal or goal, self.cruise(grid))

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
                 memory: ObstacleMemory | None = None) -> None:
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
                 memory: ObstacleMemory | None = None) -> None:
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


def make_memory(params: Mapping[str, Any] | None, layout: GridLayout) -> ObstacleMemory | None:
    """The `memory` block of a controller config; None when absent or `steps` is 0."""
    if not params or not int(params["steps"]):
        return None
    return ObstacleMemory(layout, float(params["threshold"]), tuple(params["rows"]), int(params["steps"]),
                          float(params["clearance"]), float(params["horizon"]))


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
    if name == "visbug":
        return VisBug(motion, float(params["threshold"]), int(params["rows"]), float(params["hug_rate"]),
                      float(params["m_line_tolerance"]), half_fov)
    raise ValueError(f"unknown controller {name!r}; expected v1, v2, visbug or blind")
