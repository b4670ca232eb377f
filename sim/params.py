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


# Appended only: a family's index seeds its worlds and loops. `novel` is the validation family (new
# obstacle kinds, never trained on), `unknown` the held-out test family, `assorted` and `composite` training
# families of random shapes (acquire.mixed).
FAMILIES = ("sparse", "dense", "unknown", "novel", "assorted", "composite")

Span = tuple[float, float]  # metres, an inclusive range [lo, hi] drawn uniformly


def check_span(key: str, span: Span) -> None:
    """A ValueError naming `world.obstacles.<key>` unless 0 < lo <= hi."""
    lo, hi = span
    if not 0.0 < lo <= hi:
        raise ValueError(f"world.obstacles.{key} = {list(span)}: expected a range 0 < lo <= hi")


@dataclass(frozen=True)
class Posts:
    """Thin full-height obstacles (poles, table and chair legs): `fraction` of the draws, footprint radius."""

    fraction: float
    radius: Span


@dataclass(frozen=True)
class LowObstacles:
    """The family's compact shapes at low heights (stools, boxes on the floor): `fraction` of the draws."""

    fraction: float
    height: Span


@dataclass(frozen=True)
class Bars:
    """Long thin parts: the bars of plus and ell, the frame of a gate (length across, width deep)."""

    length: Span
    width: Span


@dataclass(frozen=True)
class Slab:
    """A wall-like obstacle's length, thickness and height."""

    length: Span
    width: Span
    height: Span


@dataclass(frozen=True)
class ObstacleSizes:
    """The size distributions every family draws its own shapes from (conf/world/obstacles): each obstacle
    is a post, a low one (by their fractions) or else a standing one of the family's shape set."""

    post: Posts
    low: LowObstacles
    height: Span          # standing obstacles and posts
    box: Span             # each side of boxes and stacked boxes
    round: Span           # radius of cylinders, tiered cylinders, cones and domes
    prism: Span           # circumradius of prisms
    prism_sides: tuple[int, ...]
    bar: Bars
    wall: Slab
    brick_wall: Slab

    def __post_init__(self) -> None:
        spans = {"post.radius": self.post.radius, "low.height": self.low.height, "height": self.height,
                 "box": self.box, "round": self.round, "prism": self.prism,
                 **{f"bar.{k}": v for k, v in vars(self.bar).items()},
                 **{f"wall.{k}": v for k, v in vars(self.wall).items()},
                 **{f"brick_wall.{k}": v for k, v in vars(self.brick_wall).items()}}
        for key, span in spans.items():
            check_span(key, span)
        for key, share in (("post.fraction", self.post.fraction), ("low.fraction", self.low.fraction)):
            if not 0.0 <= share <= 1.0:
                raise ValueError(f"world.obstacles.{key} = {share}: expected a fraction in [0, 1]")
        if self.post.fraction + self.low.fraction > 1.0:
            raise ValueError(f"world.obstacles: post.fraction + low.fraction = "
                             f"{self.post.fraction + self.low.fraction:g}: expected at most 1")
        if not self.prism_sides or min(self.prism_sides) < 3:
            raise ValueError(f"world.obstacles.prism_sides = {list(self.prism_sides)}: "
                             "expected integers >= 3")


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
    obstacles: ObstacleSizes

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


# Bump when a change to sim.rollout.acquisition, sim.rollout.recorder or the worlds (sim.world, sim.bodies,
# sim.textures) alters what `record` or a patrol makes of the same parameters: bags, patrols' too, are
# reused by a hash of the parameters and this. 3: empty runs counted over the run,
# not per world. 4: every obstacle drawn as a post, a low one or a standing one (sim.obstacles); the
# searches of states 0 and 6 turn either way (sim.rollout.acquisition). 5: the sides of prisms and polygons
# face outward (sim.bodies; they were drawn inside out, the camera seeing their far faces). 6 is spent:
# commit d109c33 gave the assorted family irregular floors and was reverted, and bags it recorded may be on
# disk under 6, so the next change takes 7.
ACQUISITION_BEHAVIOUR = 5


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
        """From `cfg.acquire`; the stage's own keys (bags, workers, mixed, heldout, validation_family,
        patrol) are ignored."""
        stage_keys = frozenset({"bags", "bags_per_world", "workers", "mixed", "heldout", "validation_family",
                                "patrol"})
        return build_dataclass(cls, cfg, stage_keys, "acquire")
