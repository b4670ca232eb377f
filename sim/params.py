"""Dataclasses built from the config groups (`robot`, `world`, `acquire`), validated on the way in."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, TypeVar

T = TypeVar("T")


def build_dataclass(cls: type[T], cfg: Mapping[str, Any], ignore: frozenset[str] = frozenset(),
                    **nested: Any) -> T:
    """Take the dataclass's fields from `cfg`; unknown keys are an error (typos), `ignore`d ones are not."""
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = set(cfg) - names - ignore - set(nested)
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown keys {sorted(unknown)}")
    # Lists (also OmegaConf ListConfig) become tuples so the dataclasses stay hashable and frozen.
    values = {k: tuple(v) if isinstance(v, Sequence) and not isinstance(v, str) else v
              for k, v in cfg.items() if k in names and k not in nested}
    return cls(**values, **nested)


@dataclass(frozen=True)
class CameraParams:
    width: int = 80
    height: int = 64
    hfov_deg: float = 58.0
    height_m: float = 1.0
    pitch_deg: float = 35.0
    near: float = 0.05
    far: float = 12.0
    noise_std: float = 0.0
    rate_hz: float = 10.0

    @property
    def vfov_deg(self) -> float:
        """Vertical FOV for square pixels: tan(v/2) = tan(h/2) * height / width."""
        half = math.atan(math.tan(math.radians(self.hfov_deg) / 2) * self.height / self.width)
        return math.degrees(2 * half)


@dataclass(frozen=True)
class LaserParams:
    beams: int = 666
    fov_deg: float = 220.0
    range_min: float = 0.05
    range_max: float = 10.0
    height_m: float = 0.1
    mount_yaw: float = 0.0
    noise_std: float = 0.01
    rate_hz: float = 10.0


@dataclass(frozen=True)
class OdometryParams:
    rate_hz: float = 20.0
    linear_noise: float = 0.01
    angular_noise: float = 0.01
    yaw_drift: float = 0.001


@dataclass(frozen=True)
class RobotParams:
    name: str = "tiago"
    diameter: float = 0.54
    max_linear: float = 0.5
    max_angular: float = 1.0
    camera: CameraParams = CameraParams()
    laser: LaserParams = LaserParams()
    odometry: OdometryParams = OdometryParams()

    @property
    def radius(self) -> float:
        return self.diameter / 2

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any]) -> RobotParams:
        """From `cfg.robot`; `topics` and `frames` belong to the bag writer and are ignored."""
        return build_dataclass(
            cls, cfg, frozenset({"topics", "frames"}),
            camera=build_dataclass(CameraParams, cfg.get("camera", {})),
            laser=build_dataclass(LaserParams, cfg.get("laser", {})),
            odometry=build_dataclass(OdometryParams, cfg.get("odometry", {})),
        )


@dataclass(frozen=True)
class Randomize:
    """Domain randomization switches; off means the family's fixed default look."""

    floor: bool = True
    walls: bool = True
    obstacles: bool = True
    light: bool = True


FAMILIES = ("sparse", "dense", "unknown")


@dataclass(frozen=True)
class WorldSpec:
    family: str = "dense"
    seed: int = 0
    arena_size: float = 14.0
    obstacle_count: tuple[int, int] = (12, 18)
    wall_height: float = 1.5
    min_gap: float = 1.0  # m between obstacles (and walls): the robot fits through every gap
    shadows: bool = True
    randomize: Randomize = Randomize()

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ValueError(f"world family {self.family!r} not in {FAMILIES}")
        lo, hi = self.obstacle_count
        if not 0 <= lo <= hi:
            raise ValueError(f"obstacle_count {self.obstacle_count} is not an inclusive range")

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any], seed: int) -> WorldSpec:
        """From `cfg.world` and the world's seed."""
        randomize = build_dataclass(Randomize, cfg.get("randomize", {}))
        spec = build_dataclass(cls, cfg, randomize=randomize, seed=int(seed))
        lo, hi = spec.obstacle_count
        return cls(**{**spec.__dict__, "obstacle_count": (int(lo), int(hi))})


# Bump when a change to sim.rollout.acquisition or sim.rollout.recorder alters what `record` makes of the
# same parameters: bags are reused by a hash of the parameters and this. 3: empty runs counted over the run,
# not per world.
ACQUISITION_BEHAVIOUR = 3


@dataclass(frozen=True)
class AcquisitionParams:
    """Thesis 4.1.4-4.1.5: D, safe_d, r (margin), n (empty_every) and the controller's limits."""

    recording_distance: float = 3.0
    safe_d: float = 0.45
    margin: float = 0.3
    empty_every: int = 5
    turn_deg: tuple[float, float] = (60.0, 150.0)
    speed: float = 0.5
    turn_speed: float = 1.0
    timeout_s: float = 40.0
    goal_tolerance: float = 0.02
    heading_tolerance: float = 0.01
    goal_slack: float = 0.2
    stop_distance: float = 0.05

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any]) -> AcquisitionParams:
        """From `cfg.acquire`; the stage's own keys (bags, workers, mixed, heldout, patrol) are ignored."""
        stage_keys = frozenset({"bags", "bags_per_world", "workers", "mixed", "heldout", "patrol"})
        params = build_dataclass(cls, cfg, stage_keys)
        lo, hi = params.turn_deg
        return cls(**{**params.__dict__, "turn_deg": (float(lo), float(hi))})
