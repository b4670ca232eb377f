"""Head camera (TinyRenderer RGB) and base laser (one rayTestBatch per scan, or for the beams read alone)."""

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

    def noise(self, rng: np.random.Generator) -> np.ndarray:
        """One scan's range noise (m), every beam's: drawn whatever is cast, so the stream is the same."""
        return rng.standard_normal(self.params.beams) * self.params.noise_std

    def cast(self, pose: Pose2D, noise: np.ndarray, beams: np.ndarray | None = None) -> np.ndarray:
        """float32 ranges of `beams` (all by default) from `pose` with `noise` (`noise()`'s draw) added;
        inf where a beam has no return within range_max. A beam cast alone gives the same range as in
        the whole scan: Bullet tests each ray on its own, and every number here is computed elementwise
        on the same values."""
        lp = self.params
        world_angles = self.angles + lp.mount_yaw + pose.yaw
        c, s = np.cos(world_angles), np.sin(world_angles)  # all beams: the same values however many are cast
        if beams is not None:
            c, s, noise = c[beams], s[beams], noise[beams]
        dirs = np.stack([c, s, np.zeros_like(c)], 1)
        origin = np.array([pose.x, pose.y, lp.height_m])
        hits = p.rayTestBatch(origin + lp.range_min * dirs, origin + lp.range_max * dirs,
                              physicsClientId=self.client)
        body_ids, _, fractions, _, _ = zip(*hits, strict=True)  # transposed in C: 4x faster than a loop
        fraction = np.array(fractions, dtype=np.float64)
        ranges = lp.range_min + fraction * (lp.range_max - lp.range_min)
        # min(max()) is np.clip's result (no NaN here) at a third of its overhead
        ranges = np.minimum(np.maximum(ranges + noise, lp.range_min), lp.range_max)
        return np.where(np.array(body_ids) >= 0, ranges, np.inf).astype(np.float32)
