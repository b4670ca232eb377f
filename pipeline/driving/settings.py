"""The drive stage's settings: the `drive` group as typed dataclasses, keys as in conf/drive."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from omegaconf import DictConfig

from pipeline.driving.failures import FailureSettings
from pipeline.runtime.config import build_settings


@dataclass(frozen=True)
class PrototypeSettings:
    """`drive.prototype`: the scenes of the prototype tests (thesis 4.4.3) and their pass marks."""

    empty_frames: int
    rise: float
    empty_limit: float
    distances: tuple[float, ...]
    pass_distance_fraction: float
    range_distances: tuple[float, ...]
    range_bearing_deg: float
    pass_auc: float
    floor_families: tuple[str, ...]
    floor_frames: int
    floor_limit: float


@dataclass(frozen=True)
class VideoSettings:
    """`drive.video`: drive.mp4's episode and the size of both videos."""

    family: str
    fps: float
    frames: int
    height: int
    bag_frames: int


@dataclass(frozen=True)
class SetCounts:
    """Loops per family of each loop set (the `count_key`s of pipeline/drive.py's SETS). As
    `drive.oracle_loops`: the laser oracle drives the first loops of each set (at most the set's
    `drive.loops`), the camera's own, so the two arms are compared on the same loops; as an upper bound
    it needs fewer of them than the camera."""

    validation: int
    validation_small: int
    test: int
    small: int


@dataclass(frozen=True)
class LoopCounts(SetCounts):
    """`drive.loops`: loops per family of each set; blind drives the first `blind` test loops."""

    blind: int


@dataclass(frozen=True)
class ObstacleShares:
    """The shares of thin posts and low obstacles among a loop set's obstacles (`drive.loop_obstacles`)."""

    post: float
    low: float


@dataclass(frozen=True)
class LoopObstacles:
    """`drive.loop_obstacles`: validation and test loops (`standard`), the small-obstacle loops (`small`)."""

    standard: ObstacleShares
    small: ObstacleShares


@dataclass(frozen=True)
class DriveSettings:
    """The `drive` group."""

    families: tuple[str, ...]  # test loops
    validation_families: tuple[str, ...]  # validation loops
    arms: tuple[str, ...]
    loops: LoopCounts
    oracle_loops: SetCounts
    loop_obstacles: LoopObstacles
    workers: int
    mirror_average: bool
    pair_every: int
    failures: FailureSettings
    prototype: PrototypeSettings
    video: VideoSettings
    bags: Literal["filmed", "all", "none"]  # episodes written as MCAP bags (reports/drive/episodes/)

    @classmethod
    def from_group(cls, group: DictConfig) -> DriveSettings:
        return build_settings(cls, group, "drive")
