"""One closed-loop drive around a waypoint loop: perceive, decide, step, and score the run (thesis 4.5).

The controller sees only what `perceive` returns and the odometry; the ground truth and the world's
exact footprints serve the scoring alone, among it where the first collision touched the robot.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from sim.control.motion import Controller, Point, goal_reached
from sim.geometry import to_robot
from sim.obstacles import Footprints, Obstacle, placed_footprint
from sim.robot import arc
from sim.rollout.scenarios import LoopShape
from sim.simulator import Simulator
from sim.types import Command, Pose2D

Observe = Callable[[Simulator], Any]
# What `perceive` makes of an observation (an occupancy grid, or None for the blind arm): `on_step` is
# handed the same type.
Grid = TypeVar("Grid", bound="np.ndarray | None")
# Directions probed around the refused pose for the touched point: 5 degree steps.
CONTACT_DIRECTIONS = np.linspace(-math.pi, math.pi, 72, endpoint=False)
WALL_OR_OBSTACLE_M = 0.05  # a touched point farther than this from every obstacle's footprint is the wall's


@dataclass(frozen=True)
class Limits:
    """When an episode ends: control period, simulated time limit, collisions tolerated."""

    control_dt: float
    timeout_s: float
    max_collisions: int
    goal_tolerance: float


@dataclass(frozen=True)
class LoopSettings:
    """The `loop` group: the loops' shape, the control rate and an episode's limits."""

    shape: LoopShape
    control_hz: float
    timeout_s: float
    max_collisions: int

    def limits(self, goal_tolerance: float) -> Limits:
        return Limits(1.0 / self.control_hz, self.timeout_s, self.max_collisions, goal_tolerance)


@dataclass(frozen=True)
class Contact:
    """A collision: when, the robot's true pose (world frame; a refused move leaves it where it decided),
    the touched point of its rim in its own frame (x ahead, y left), found on the world's footprints,
    and what it touched."""

    time_s: float
    pose: tuple[float, float, float]
    point: tuple[float, float]
    reversing: bool  # the refused move went backwards
    touched: str = ""  # the obstacle's shape and height (`touched_obstacle`), or "wall"

    @property
    def bearing(self) -> float:
        """Direction of the touched point from the direction of travel (rad, left positive)."""
        x, y = self.point
        return math.atan2(-y, -x) if self.reversing else math.atan2(y, x)


@dataclass
class EpisodeResult:
    """Scores of one episode; `success` = every waypoint of the loop reached without a collision."""

    success: bool
    waypoints_reached: int
    waypoints: int
    collisions: int
    time_s: float
    path_length: float
    min_clearance: float
    timed_out: bool
    step_ms: list[float] = field(default_factory=list)
    step_cpu_ms: list[float] = field(default_factory=list)
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)  # true poses, one a step
    contact: Contact | None = None  # the first collision


def contact_of(sim: Simulator, pose: Pose2D, command: Command, dt: float, robot_radius: float) -> Contact:
    """Where the refused move from `pose` would have touched: the rim point of the refused pose deepest
    inside a footprint (obstacle or wall), in the robot frame of `pose`."""
    limits = sim.params
    v = max(-limits.max_linear, min(limits.max_linear, command.linear))
    w = max(-limits.max_angular, min(limits.max_angular, command.angular))
    target = arc(pose, v, w, dt)  # as the robot computed it before refusing it
    rim = [(target.x + robot_radius * math.cos(target.yaw + a),
            target.y + robot_radius * math.sin(target.yaw + a)) for a in CONTACT_DIRECTIONS]
    deepest = min(rim, key=lambda point: sim.world.clearance(*point))
    x, y = to_robot(deepest, pose)
    return Contact(float(sim.time), (float(pose.x), float(pose.y), float(pose.yaw)), (float(x), float(y)),
                   bool(v < 0), touched_obstacle(sim.world.obstacles, deepest))


def touched_obstacle(obstacles: Sequence[Obstacle], point: tuple[float, float]) -> str:
    """The obstacle whose footprint lies nearest `point`, as "shape height", e.g. "plus 0.35m" (low
    obstacles and posts show in the height and the shape), or "wall" when no obstacle is within 5 cm."""
    best, name = math.inf, "wall"
    for obstacle in obstacles:
        footprint = Footprints()
        footprint.add(*placed_footprint(obstacle.spec))
        distance = footprint.clearance(*point)
        if distance < best:
            best, name = distance, f"{obstacle.shape} {obstacle.spec.height:.2f}m"
    return name if best < WALL_OR_OBSTACLE_M else "wall"


def run_episode(sim: Simulator, goals: Sequence[Point], controller: Controller, observe: Observe,
                perceive: Callable[[Any], Grid], limits: Limits, robot_radius: float,
                on_step: Callable[[Simulator, Any, Grid, Command], None] | None = None,
                on_contact: Callable[[Simulator, Grid], None] | None = None,
                on_goal: Callable[[Point], None] | None = None) -> EpisodeResult:
    """Drive to each goal (world frame) in turn, switching on odometry (eq. 12), until the loop is
    closed, the time runs out or `limits.max_collisions` collisions happened.

    `observe` reads the sensor (simulator work, untimed); `step_ms` times the control step proper,
    `perceive` (e.g. inference) plus the controller's decision, on the wall clock and `step_cpu_ms` on
    this thread's CPU clock (what one core spends, even when other processes share it).
    `on_contact` gets each new collision right after it, with the grid the refused move was decided on:
    the robot still stands where it perceived it. `on_goal` gets each waypoint (odometry frame) as it
    becomes the one driven to, the first before the first step.
    """
    controller.reset()
    start = sim.ground_truth().pose
    # Odometry starts at the origin of its own frame: the goals as the robot knows them.
    waypoints = [to_robot(goal, start) for goal in goals]
    trajectory = [(start.x, start.y, start.yaw)]
    reached, collisions, length = 0, 0, 0.0
    clearance = sim.world.clearance(start.x, start.y) - robot_radius
    was_blocked = False
    contact: Contact | None = None
    step_ms: list[float] = []
    step_cpu_ms: list[float] = []
    if on_goal is not None and waypoints:
        on_goal(waypoints[0])
    while reached < len(waypoints) and sim.time < limits.timeout_s and collisions < limits.max_collisions:
        observation = observe(sim)
        pose = sim.odometry().pose
        tick, cpu_tick = time.perf_counter(), time.thread_time()
        grid = perceive(observation)
        command = controller.act(grid, pose, waypoints[reached])
        step_ms.append((time.perf_counter() - tick) * 1e3)
        step_cpu_ms.append((time.thread_time() - cpu_tick) * 1e3)
        if on_step is not None:
            on_step(sim, observation, grid, command)
        before = Pose2D(*trajectory[-1])
        blocked = sim.step(command.linear, command.angular, limits.control_dt)
        if blocked and not was_blocked:  # a contact held over several steps is one
            collisions += 1
            if contact is None:
                contact = contact_of(sim, before, command, limits.control_dt, robot_radius)
            if on_contact is not None:
                on_contact(sim, grid)
        was_blocked = blocked
        truth = sim.ground_truth().pose
        length += math.dist(trajectory[-1][:2], (truth.x, truth.y))
        trajectory.append((truth.x, truth.y, truth.yaw))
        clearance = min(clearance, sim.world.clearance(truth.x, truth.y) - robot_radius)
        if goal_reached(sim.odometry().pose, waypoints[reached], limits.goal_tolerance):
            reached += 1
            if on_goal is not None and reached < len(waypoints):
                on_goal(waypoints[reached])
    return EpisodeResult(
        success=reached == len(waypoints) and collisions == 0, waypoints_reached=reached,
        waypoints=len(waypoints), collisions=collisions, time_s=float(sim.time), path_length=length,
        min_clearance=float(clearance), timed_out=reached < len(waypoints) and sim.time >= limits.timeout_s,
        step_ms=step_ms, step_cpu_ms=step_cpu_ms, trajectory=trajectory, contact=contact,
    )
