"""Patrol recordings: a waypoint loop driven by the avoidance controller on the laser, every control
step recorded (camera, scan, odometry, ground truth), so that training sees the views of a drive.

The straight runs of the acquisition machine (thesis 4.1) always face an obstacle 0.45-3.65 m ahead
or an empty corridor; a drive also looks past obstacles at an angle, along free floor towards
distant walls and at obstacles met mid-turn. Labels come later, from the same laser and odometry
rules as any bag (extract): the frames of turns simply get their far rows masked.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from sim.controllers import Controller, Point
from sim.episode import EpisodeResult, Limits, run_episode
from sim.simulator import Simulator
from sim.types import CameraFrame, LaserScanData, OdometryData, Recording

LaserPerceive = Callable[[LaserScanData], np.ndarray]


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
