"""Head camera (TinyRenderer RGB) and base laser (one rayTestBatch per scan), both posed from the base."""

from __future__ import annotations

import math

import numpy as np

from sim.bullet import p
from sim.params import CameraParams, LaserParams
from sim.types import Pose2D
from sim.world import Light


class Camera:
    """RGB camera `height_m` above the base centre, pitched down by `pitch_deg`."""

    def __init__(self, client: int, params: CameraParams, light: Light) -> None:
        self.client, self.params, self.light = client, params, light
        self.projection = p.computeProjectionMatrixFOV(params.vfov_deg, params.width / params.height,
                                                       params.near, params.far)

    def capture(self, pose: Pose2D, rng: np.random.Generator) -> np.ndarray:
        """The (height, width, 3) uint8 image seen from `pose`, with optional Gaussian pixel noise."""
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        pitch = math.radians(self.params.pitch_deg)
        eye = (pose.x, pose.y, self.params.height_m)
        forward = (c * math.cos(pitch), s * math.cos(pitch), -math.sin(pitch))
        up = (c * math.sin(pitch), s * math.sin(pitch), math.cos(pitch))
        view = p.computeViewMatrix(eye, tuple(e + f for e, f in zip(eye, forward, strict=True)), up)
        light = self.light
        _, _, rgba, _, _ = p.getCameraImage(
            self.params.width, self.params.height, view, self.projection,
            renderer=p.ER_TINY_RENDERER, lightDirection=light.direction, lightColor=light.color,
            lightAmbientCoeff=light.ambient, lightDiffuseCoeff=light.diffuse,
            lightSpecularCoeff=light.specular, shadow=int(light.shadow),
            flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.params.height, self.params.width, 4)[..., :3]
        if self.params.noise_std > 0.0:
            noisy = rgb + rng.normal(0.0, self.params.noise_std, rgb.shape)
            return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        return np.ascontiguousarray(rgb)


class Laser:
    """Planar laser at `height_m`; beam i at angle_min + i * angle_increment in the laser frame."""

    def __init__(self, client: int, params: LaserParams) -> None:
        self.client, self.params = client, params
        self.angle_min = -math.radians(params.fov_deg) / 2
        self.angle_increment = math.radians(params.fov_deg) / (params.beams - 1)
        self.angles = self.angle_min + np.arange(params.beams) * self.angle_increment

    def scan(self, pose: Pose2D, rng: np.random.Generator) -> np.ndarray:
        """float32 ranges from `pose`; inf where a beam has no return within range_max."""
        lp = self.params
        world_angles = self.angles + lp.mount_yaw + pose.yaw
        dirs = np.stack([np.cos(world_angles), np.sin(world_angles), np.zeros_like(world_angles)], 1)
        origin = np.array([pose.x, pose.y, lp.height_m])
        hits = p.rayTestBatch(origin + lp.range_min * dirs, origin + lp.range_max * dirs,
                              physicsClientId=self.client)
        body_ids, _, fractions, _, _ = zip(*hits, strict=True)  # transposed in C: 4x faster than a loop
        body = np.array(body_ids, dtype=np.int64)
        fraction = np.array(fractions, dtype=np.float64)
        ranges = lp.range_min + fraction * (lp.range_max - lp.range_min)
        noise = rng.standard_normal(lp.beams) * lp.noise_std  # drawn always: stream independent of hits
        ranges = np.where(body >= 0, np.clip(ranges + noise, lp.range_min, lp.range_max), np.inf)
        return ranges.astype(np.float32)
