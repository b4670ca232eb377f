"""Plain data records the simulator produces and consumes: poses, velocity commands, sensor messages and
finished recordings.

Stamps are simulated seconds on the simulator's base stamp (see `Simulator.stamp`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position in metres, yaw in radians (counter-clockwise from +x)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Command:
    """Velocities for the differential drive: m/s forward, rad/s counter-clockwise."""

    linear: float
    angular: float


@dataclass(frozen=True)
class CameraFrame:
    """One RGB image, (height, width, 3) uint8."""

    stamp: float
    rgb: np.ndarray


@dataclass(frozen=True)
class LaserScanData:
    """One planar scan in the laser frame, ROS `sensor_msgs/LaserScan` layout.

    `ranges` is float32; a beam without a return is `inf` (the ROS convention), never `range_max`.
    """

    stamp: float
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray

    @property
    def angle_max(self) -> float:
        return self.angle_min + (len(self.ranges) - 1) * self.angle_increment

    def angles(self) -> np.ndarray:
        return self.angle_min + np.arange(len(self.ranges)) * self.angle_increment


@dataclass(frozen=True)
class OdometryData:
    """A pose with the twist that produced it (linear m/s along x, angular rad/s)."""

    stamp: float
    pose: Pose2D
    linear: float
    angular: float


@dataclass
class Recording:
    """One straight run of thesis state 4: sensor streams from P_s to P_g.

    `kind` is "obstacle" (towards an obstacle found in state 0) or "empty" (state 6).
    `start`/`goal` are P_s and P_g in world coordinates (yaw = the run's heading).
    `timeouts` counts state timeouts (state number -> count) since the previous recording;
    `collisions` counts moves refused during this recording.
    """

    kind: str
    camera: list[CameraFrame]
    scans: list[LaserScanData]
    odometry: list[OdometryData]
    ground_truth: list[OdometryData]
    start: Pose2D
    goal: Pose2D
    timeouts: dict[int, int] = field(default_factory=dict)
    collisions: int = 0
