"""`Simulator`: one PyBullet client with a seeded world, the robot and its sensors, on a simulated clock.

The simulator times its own renders and full scans (`sensor_times`): the cost of the frames a job
recorded, the yardstick of the acquire stage's frame rate, at no extra sensor call.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sim.bullet import connect, release
from sim.obstacles import ObstacleSpec
from sim.params import RobotParams, WorldSpec
from sim.robot import Robot
from sim.sensors import Camera, Laser
from sim.types import CameraFrame, LaserScanData, OdometryData, Pose2D
from sim.world import World, build_world

STAMP_BASE = 1.7e9  # seconds: bag stamps look like real (2023) times
STAMP_PER_SEED = 3600.0  # each world seed starts an hour later, so bags from different worlds never overlap
START_CLEARANCE = 0.3  # m kept around the random start pose


@dataclass
class SensorTimes:
    """Seconds spent in the camera renders and the full laser scans made so far, and how many."""

    render_s: float = 0.0
    renders: int = 0
    scan_s: float = 0.0
    scans: int = 0

    def means(self) -> tuple[float, float] | None:
        """(render, scan) seconds of one call; None until both were made."""
        if not self.renders or not self.scans:
            return None
        return self.render_s / self.renders, self.scan_s / self.scans


class PendingScan:
    """The laser scan of one instant (the pose and stamp of when it was made), cast only as far as it is
    read: `beam(i)` casts beam i alone, `data()` the whole scan, once. Its noise is drawn when it is made,
    so the laser's random stream is the same whether it is cast in full, in part or not at all."""

    def __init__(self, sim: Simulator) -> None:
        self._sim = sim
        self._pose, self._stamp = sim.robot.pose, sim.stamp
        self._noise = sim._laser.noise(sim._laser_rng)
        self._data: LaserScanData | None = None

    @property
    def cast(self) -> bool:
        """Whether the whole scan was cast."""
        return self._data is not None

    def beam(self, index: int) -> float:
        """Beam `index`'s range (inf: no return), as `data().ranges[index]` holds it."""
        if self._data is not None:
            return float(self._data.ranges[index])
        return float(self._sim._laser.cast(self._pose, self._noise, np.array([index]))[0])

    def ranges(self) -> np.ndarray:
        """`data().ranges`."""
        return self.data().ranges

    def data(self) -> LaserScanData:
        """The whole scan (timed into the simulator's `sensor_times`)."""
        if self._data is None:
            start = time.perf_counter()
            laser, lp = self._sim._laser, self._sim.params.laser
            ranges = laser.cast(self._pose, self._noise)
            self._data = LaserScanData(self._stamp, laser.angle_min, laser.angle_increment, lp.range_min,
                                       lp.range_max, ranges)
            times = self._sim.sensor_times
            times.scan_s += time.perf_counter() - start
            times.scans += 1
        return self._data


class Simulator:
    """A world of `world` (seeded by world.seed), the robot starting at a free pose drawn from `seed`.

    Stamps are `stamp_base + time`; by default STAMP_BASE + STAMP_PER_SEED * (world.seed % 100000).
    """

    def __init__(self, world: WorldSpec, robot: RobotParams, seed: int, gui: bool = False, *,
                 stamp_base: float | None = None, start: Pose2D | None = None,
                 extra_obstacles: tuple[ObstacleSpec, ...] = ()) -> None:
        start_rng, odom_rng, camera_rng, laser_rng = (
            np.random.default_rng(s) for s in np.random.SeedSequence([seed, world.seed]).spawn(4))
        self.client = connect(gui)
        self.params = robot
        self.world: World = build_world(self.client, world, extra_obstacles)
        if start is None:
            x, y = self.world.sample_free(start_rng, robot.radius + START_CLEARANCE)
            start = Pose2D(x, y, float(start_rng.uniform(-np.pi, np.pi)))
        self.robot = Robot(self.client, robot, self.world, start, odom_rng)
        self._camera = Camera(self.client, robot.camera, self.world.light)
        self._laser = Laser(self.client, robot.laser)
        self._camera_rng, self._laser_rng = camera_rng, laser_rng
        self.sensor_times = SensorTimes()
        self.time = 0.0
        if stamp_base is None:
            stamp_base = STAMP_BASE + STAMP_PER_SEED * (world.seed % 100000)
        self.stamp_base = stamp_base

    @property
    def stamp(self) -> float:
        return self.stamp_base + self.time

    @property
    def collisions(self) -> int:
        return self.robot.collisions

    def step(self, v: float, w: float, dt: float) -> bool:
        """Advance the clock by dt driving (v, w); True if the move was refused (a collision)."""
        blocked = self.robot.move(v, w, dt)
        self.time += dt
        return blocked

    def camera(self) -> CameraFrame:
        start = time.perf_counter()
        frame = CameraFrame(self.stamp, self._camera.capture(self.robot.pose, self._camera_rng))
        self.sensor_times.render_s += time.perf_counter() - start
        self.sensor_times.renders += 1
        return frame

    def scan(self) -> LaserScanData:
        return self.pending_scan().data()

    def pending_scan(self) -> PendingScan:
        """This instant's scan, cast only as far as it is read (`PendingScan`); the laser's stream moves
        on by one scan either way, as with `scan()`."""
        return PendingScan(self)

    def scan_aside(self, rng: np.random.Generator) -> LaserScanData:
        """This instant's scan with its noise drawn from `rng`: for a recorder, so the laser's own stream,
        and every scan a run uses, stays as it would be without it."""
        laser, lp = self._laser, self.params.laser
        ranges = laser.cast(self.robot.pose, laser.noise(rng))
        return LaserScanData(self.stamp, laser.angle_min, laser.angle_increment, lp.range_min, lp.range_max,
                             ranges)

    def laser_angles(self) -> np.ndarray:
        """Beam angles in the laser frame, as every scan's `LaserScanData.angles()` gives them."""
        return self._laser.angle_min + np.arange(self.params.laser.beams) * self._laser.angle_increment

    def odometry(self) -> OdometryData:
        """The drifting wheel-odometry estimate, in the odom frame (origin = start pose)."""
        return OdometryData(self.stamp, self.robot.odom, self.robot.odom_v, self.robot.odom_w)

    def ground_truth(self) -> OdometryData:
        """The true pose in the world frame."""
        return OdometryData(self.stamp, self.robot.pose, self.robot.v, self.robot.w)

    def close(self) -> None:
        if self.client >= 0:
            release(self.client)
            self.client = -1

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
