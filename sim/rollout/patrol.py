"""Patrol recordings: a waypoint loop driven by the avoidance controller on the laser, every control
step recorded (camera, scan, odometry, ground truth), so that training sees the views of a drive.

The straight runs of the acquisition machine (thesis 4.1) always face an obstacle 0.45-3.65 m ahead
or an empty corridor; a drive also looks past obstacles at an angle, along free floor towards
distant walls and at obstacles met mid-turn. Labels come later, from the same laser and odometry
rules as any bag (extract): the frames of turns simply get their far rows masked.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sim.control.motion import Controller, Point
from sim.rollout.episode import EpisodeResult, Limits, run_episode
from sim.simulator import Simulator
from sim.types import CameraFrame, Command, LaserScanData, OdometryData, Pose2D, Recording

LaserPerceive = Callable[[LaserScanData], np.ndarray]


@dataclass(frozen=True)
class Disturbance:
    """Random yaw-rate offsets, each held for `hold_steps` control steps (DART, Laskey et al. 2017):
    the driver is pushed off its own clean path and recovers, so the recording also shows what a
    less certain driver, the camera, runs into: obstacles closer, at the edge of the view."""

    rate: float  # rad/s, the largest offset; 0 leaves the driver alone
    hold_steps: int


class Disturbed(Controller):
    """`controller` with a `Disturbance` added to its angular velocity, within its motion's limit."""

    def __init__(self, controller: Controller, disturbance: Disturbance, rng: np.random.Generator) -> None:
        super().__init__(controller.motion)
        self.controller, self.disturbance, self.rng = controller, disturbance, rng
        self._steps, self._offset = 0, 0.0

    def reset(self) -> None:
        self.controller.reset()
        self._steps, self._offset = 0, 0.0

    def act(self, grid: np.ndarray | None, pose: Pose2D, goal: Point) -> Command:
        command = self.controller.act(grid, pose, goal)
        if self._steps % self.disturbance.hold_steps == 0:
            self._offset = float(self.rng.uniform(-self.disturbance.rate, self.disturbance.rate))
        self._steps += 1
        limit = self.motion.max_angular
        angular = max(-limit, min(limit, command.angular + self._offset))
        return Command(command.linear, angular)


def record_patrol(sim: Simulator, goals: Sequence[Point], controller: Controller, perceive: LaserPerceive,
                  limits: Limits, robot_radius: float) -> tuple[Recording, EpisodeResult]:
    """Drive the loop with `perceive(scan)` as the controller's grid and record each step's sensors.

    The camera frame, scan and odometry of a step share one simulated instant, so extract syncs them
    exactly; the recording keeps whatever happened (a collision included: its labels are still true).
    """
    camera: list[CameraFrame] = []
    scans: list[LaserScanData] = []
    odometry: list[OdometryData] = []
    ground_truth: list[OdometryData] = []

    def on_step(s: Simulator, scan: LaserScanData, _grid: object, _command: object) -> None:
        camera.append(s.camera())
        scans.append(scan)
        odometry.append(s.odometry())
        ground_truth.append(s.ground_truth())

    start = sim.ground_truth().pose
    result = run_episode(sim, goals, controller, Simulator.scan, perceive, limits, robot_radius, on_step)
    recording = Recording("patrol", camera, scans, odometry, ground_truth, start=start,
                          goal=sim.ground_truth().pose, collisions=result.collisions)
    return recording, result
