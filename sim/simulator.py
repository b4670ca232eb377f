"""`Simulator`: one PyBullet client with a seeded world, the robot and its sensors, on a simulated clock."""

from __future__ import annotations

import numpy as np

from sim.bullet import connect, p
from sim.obstacles import ObstacleSpec
from sim.params import RobotParams, WorldSpec
from sim.robot import Robot
from sim.sensors import Camera, Laser
from sim.types import CameraFrame, LaserScanData, OdometryData, Pose2D
from sim.world import World, build_world

STAMP_BASE = 1.7e9  # seconds: bag stamps look like real (2023) times
STAMP_PER_SEED = 3600.0  # each world seed starts an hour later, so bags from different worlds never overlap
START_CLEARANCE = 0.3  # m kept around the random start pose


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
        return CameraFrame(self.stamp, self._camera.capture(self.robot.pose, self._camera_rng))

    def scan(self) -> LaserScanData:
        lp = self.params.laser
        ranges = self._laser.scan(self.robot.pose, self._laser_rng)
        return LaserScanData(self.stamp, self._laser.angle_min, self._laser.angle_increment,
                             lp.range_min, lp.range_max, ranges)

    def odometry(self) -> OdometryData:
        """The drifting wheel-odometry estimate, in the odom frame (origin = start pose)."""
        return OdometryData(self.stamp, self.robot.odom, self.robot.odom_v, self.robot.odom_w)

    def ground_truth(self) -> OdometryData:
        """The true pose in the world frame."""
        return OdometryData(self.stamp, self.robot.pose, self.robot.v, self.robot.w)

    def close(self) -> None:
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
