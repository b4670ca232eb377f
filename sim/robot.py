"""Kinematic TIAGo-like differential-drive base: exact arcs, refused moves on contact, drifting odometry."""

from __future__ import annotations

import math

import numpy as np

from sim.bullet import p
from sim.params import RobotParams
from sim.types import Pose2D
from sim.world import World

BODY_HEIGHT = 0.4  # visual only: below every camera ray (they reach the floor 1 m ahead)


def arc(pose: Pose2D, v: float, w: float, dt: float) -> Pose2D:
    """Pose after driving (v, w) for dt on the exact circular arc (a straight line for w = 0)."""
    yaw = pose.yaw + w * dt
    if abs(w) < 1e-12:
        return Pose2D(pose.x + v * dt * math.cos(pose.yaw), pose.y + v * dt * math.sin(pose.yaw), pose.yaw)
    r = v / w
    return Pose2D(pose.x + r * (math.sin(yaw) - math.sin(pose.yaw)),
                  pose.y - r * (math.cos(yaw) - math.cos(pose.yaw)), yaw)


class Robot:
    """The base of one simulator: ground-truth pose, odometry estimate and collision count.

    Odometry starts at the origin of its own frame and integrates each accepted move with
    multiplicative noise plus a systematic yaw drift per metre (sign drawn once, like unequal wheels).
    """

    def __init__(self, client: int, params: RobotParams, world: World, start: Pose2D,
                 rng: np.random.Generator) -> None:
        self.client, self.params, self.world, self.rng = client, params, world, rng
        self.pose = start
        self.odom = Pose2D(0.0, 0.0, 0.0)
        self.v = self.w = 0.0  # actual twist of the last step
        self.odom_v = self.odom_w = 0.0  # the twist odometry measured
        self.collisions = 0
        self.yaw_bias = params.odometry.yaw_drift * (1.0 if rng.random() < 0.5 else -1.0)
        if not world.is_free(start.x, start.y, params.radius):
            raise ValueError(f"start pose {start} overlaps an obstacle")
        visual = p.createVisualShape(p.GEOM_CYLINDER, radius=params.radius, length=BODY_HEIGHT,
                                     rgbaColor=(0.25, 0.25, 0.28, 1.0), physicsClientId=client)
        # No collision shape: the laser must not see the robot, and contacts are checked on footprints.
        self.body = p.createMultiBody(0.0, -1, visual, basePosition=self._position(), physicsClientId=client)

    def _position(self) -> tuple[float, float, float]:
        return (self.pose.x, self.pose.y, BODY_HEIGHT / 2)

    def move(self, v: float, w: float, dt: float) -> bool:
        """Drive (v, w) for dt, clipped to the base's limits; True (and no motion) if it would touch
        an obstacle or wall. Rotation in place never touches: the footprint is a circle."""
        v = max(-self.params.max_linear, min(self.params.max_linear, float(v)))
        w = max(-self.params.max_angular, min(self.params.max_angular, float(w)))
        noise = self.rng.standard_normal(2)  # drawn every step so the stream does not depend on contacts
        target = arc(self.pose, v, w, dt)
        if v != 0.0 and not self.world.is_free(target.x, target.y, self.params.radius):
            self.collisions += 1
            self.v = self.w = self.odom_v = self.odom_w = 0.0
            return True
        self.pose, self.v, self.w = target, v, w
        odo = self.params.odometry
        dist = v * dt * (1.0 + odo.linear_noise * noise[0])
        turn = w * dt * (1.0 + odo.angular_noise * noise[1]) + self.yaw_bias * abs(v * dt)
        self.odom_v, self.odom_w = dist / dt, turn / dt
        mid = self.odom.yaw + turn / 2
        self.odom = Pose2D(self.odom.x + dist * math.cos(mid), self.odom.y + dist * math.sin(mid),
                           self.odom.yaw + turn)
        p.resetBasePositionAndOrientation(self.body, self._position(),
                                          p.getQuaternionFromEuler((0.0, 0.0, self.pose.yaw)),
                                          physicsClientId=self.client)
        return False
