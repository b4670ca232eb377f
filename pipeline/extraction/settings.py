"""The extraction's settings: the label grid, tolerances, topics and image size, read and checked once
from the `grid`, `extract` and `robot` config groups."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pipeline.bags.names import FrameNames, TopicNames
from pipeline.labelling.labels import Tolerances, grid_from_cfg
from pipeline.runtime.config import build_settings, container, params_hash
from pipeline.runtime.errors import ConfigError

STORAGE_KEYS = ("chunk_frames",)  # `extract` keys of the file layout, which change no frame or label


@dataclass(frozen=True)
class ToleranceParams:
    """`extract.tolerance`: how far a sample may lie from d_k straight ahead (metres, degrees)."""

    forward: float
    lateral: float
    heading_deg: float

    def tolerances(self) -> Tolerances:
        return Tolerances(self.forward, self.lateral, math.radians(self.heading_deg))


@dataclass(frozen=True)
class ExtractParams:
    """The `extract` group, typed: the labelling's tolerances and image size, the stage's input and splits."""

    input_dir: str
    min_valid_beam_fraction: float
    tolerance: ToleranceParams
    sync_tolerance_s: float
    image_width: int
    image_height: int
    val_fraction: float
    preview_frames: int
    chunk_frames: int  # rows per HDF5 chunk of the dataset: storage only, no part of params_hash

    @classmethod
    def from_group(cls, group: DictConfig) -> ExtractParams:
        return build_settings(cls, group, "extract")


@dataclass(frozen=True)
class ExtractSettings:
    """The parameters of labelling, read once from the config."""

    topics: TopicNames
    frames: FrameNames
    distances: np.ndarray
    edges: np.ndarray
    threshold: float
    min_valid_beam_fraction: float  # of a range's beams, for a range without obstacle to count as free
    tolerances: Tolerances
    sync_tolerance: float
    image_size: tuple[int, int]  # width, height
    default_mount_yaw: float  # used when a bag's /tf_static has no base -> laser chain

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> ExtractSettings:
        ex, robot = ExtractParams.from_group(cfg.extract), cfg.robot
        grid = grid_from_cfg(cfg)
        min_valid = ex.min_valid_beam_fraction
        if not 0.0 <= min_valid <= 1.0:
            raise ConfigError(f"extract.min_valid_beam_fraction must lie in [0, 1], got {min_valid}")
        return cls(
            topics=TopicNames.from_cfg(robot.topics),
            frames=FrameNames.from_cfg(robot.frames),
            distances=grid.distances,
            edges=grid.range_edges,
            threshold=grid.threshold,
            min_valid_beam_fraction=min_valid,
            tolerances=ex.tolerance.tolerances(),
            sync_tolerance=ex.sync_tolerance_s,
            image_size=(ex.image_width, ex.image_height),
            default_mount_yaw=float(robot.laser.mount_yaw),  # extract reads no other robot key
        )


def labelling_hash(cfg: DictConfig) -> str:
    """The dataset's `params_hash`: over the grid and the `extract` keys (but the layout's, `STORAGE_KEYS`)
    as one `extract` group, and the robot; the same value as when the grid's keys were part of `extract`,
    so no dataset changes name."""
    extract = {k: v for k, v in container(cfg.extract).items() if k not in STORAGE_KEYS}
    labelling = {"extract": {**container(cfg.grid), **extract}, "robot": container(cfg.robot)}
    return params_hash(OmegaConf.create(labelling), list(labelling))
