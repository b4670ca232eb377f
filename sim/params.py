"""Dataclasses of the config groups `robot`, `world` and `acquire`, built by `sim.typed.build_dataclass`:
their values, and their defaults, come from conf/ only."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sim.typed import build_dataclass


@dataclass(frozen=True)
class CameraParams:
    width: int
    height: int
    hfov_deg: float
    height_m: float
    pitch_deg: float
    near: float
    far: float
    noise_std: float
    rate_hz: float

    @property
    def vfov_deg(self) -> float:
        """Vertical FOV for square pixels: tan(v/2) = tan(h/2) * height / width."""
        half = math.atan(math.tan(math.radians(self.hfov_deg) / 2) * self.height / self.width)
        return math.degrees(2 * half)


@dataclass(frozen=True)
class LaserParams:
    beams: int
    fov_deg: float
    range_min: float
    range_max: float
    height_m: float
    mount_yaw: float
    noise_std: float
    rate_hz: float


@dataclass(frozen=True)
class OdometryParams:
    rate_hz: float
    linear_noise: float
    angular_noise: float
    yaw_drift: float


@dataclass(frozen=True)
class RobotParams:
    name: str
    diameter: float
    max_linear: float
    max_angular: float
    camera: CameraParams
    laser: LaserParams
    odometry: OdometryParams

    @property
    def radius(self) -> float:
        return self.diameter / 2

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any]) -> RobotParams:
        """From `cfg.robot`; `topics` and `frames` belong to the bag writer and are ignored."""
        return build_dataclass(cls, cfg, frozenset({"topics", "frames"}), "robot")


@dataclass(frozen=True)
class Randomize:
    """Domain randomization switches; off means the family's fixed default look."""

    floor: bool
    walls: bool
    obstacles: bool
    light: bool


FAMILIES = ("sparse", "dense", "unknown")


@dataclass(frozen=True)
class WorldSpec:
    family: str
    seed: int
    arena_size: float
    obstacle_count: tuple[int, int]
    wall_height: float
    min_gap: float  # m between obstacles (and walls): the robot fits through every gap
    shadows: bool
    randomize: Randomize

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ValueError(f"world family {self.family!r} not in {FAMILIES}")
        lo, hi = self.obstacle_count
        if not 0 <= lo <= hi:
            raise ValueError(f"obstacle_count {self.obstacle_count} is not an inclusive range")

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any], seed: int) -> WorldSpec:
        """From `cfg.world` and the world's seed."""
        return build_dataclass(cls, cfg, where="world", seed=seed)


# Bump when a change to sim.rollout.acquisition or sim.rollout.recorder alters what `record` makes of the
# same parameters: bags are reused by a hash of the parameters and this. 3: empty runs counted over the run,
# not per world.
ACQUISITION_BEHAVIOUR = 3


@dataclass(frozen=True)
class AcquisitionParams:
    """Thesis 4.1.4-4.1.5: D, safe_d, r (margin), n (empty_every) and the controller's limits."""

    recording_distance: float
    safe_d: float
    margin: float
    empty_every: int
    turn_deg: tuple[float, float]
    speed: float
    turn_speed: float
    timeout_s: float
    goal_tolerance: float
    heading_tolerance: float
    goal_slack: float
    stop_distance: float

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any]) -> AcquisitionParams:
        """From `cfg.acquire`; the stage's own keys (bags, workers, mixed, heldout, patrol) are ignored."""
        stage_keys = frozenset({"bags", "bags_per_world", "workers", "mixed", "heldout", "patrol"})
        return build_dataclass(cls, cfg, stage_keys, "acquire")
