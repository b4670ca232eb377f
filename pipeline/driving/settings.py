"""The drive stage's settings: the `drive` group as typed dataclasses, keys as in conf/drive."""

from __future__ import annotations

from dataclasses import dataclass

from omegaconf import DictConfig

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


@dataclass(frozen=True)
class VideoSettings:
    """`drive.video`: drive.mp4's episode and the size of both videos."""

    family: str
    fps: float
    frames: int
    height: int
    bag_frames: int


@dataclass(frozen=True)
class DriveSettings:
    """The `drive` group."""

    families: tuple[str, ...]
    seeds: int
    workers: int
    mirror_average: bool
    pair_every: int
    prototype: PrototypeSettings
    video: VideoSettings

    @classmethod
    def from_group(cls, group: DictConfig) -> DriveSettings:
        return build_settings(cls, group, "drive")
