"""A small synthetic dataset.h5 whose labels follow from the image content: an obstacle block drawn in
the column band of its range, higher and smaller the farther it is, so a CNN can learn the mapping."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pipeline.dataset.schema import DatasetMeta
from pipeline.dataset.writer import write_dataset


class SyntheticBag(NamedTuple):
    """One bag of the synthetic dataset: its family, split and group (world)."""

    family: str
    split: str
    group: str


# 4 train bags from two worlds, 1 val and 1 test bag (the held-out `unknown` family)
DEFAULT_BAGS = tuple(SyntheticBag(family, split, f"{family}/world-{world}") for family, split, world in (
    ("dense", "train", 0), ("dense", "train", 0), ("dense", "train", 1), ("dense", "train", 1),
    ("dense", "val", 2), ("unknown", "test", 3)))


def write_synthetic_dataset(path: Path, frames: int = 600, height: int = 32, width: int = 40,
                            positions: int = 6, ranges: int = 3, seed: int = 0,
                            bags: Sequence[SyntheticBag] = DEFAULT_BAGS, chunk_frames: int = 256) -> Path:
    """Write `frames` frames over `bags`, in equal runs of frames (default: 4 train, 1 val, 1 test).

    A frame holds at most one obstacle at distance index k0 in range r: labels (k, r) are 1 for k >= k0
    (within reach from those positions); cells beyond k0 + 1 are unknown (the robot cannot pass it),
    plus 10 % unknown at random. Test-split obstacles are blue instead of red.
    """
    rng = np.random.default_rng(seed)
    bag_index = np.repeat(np.arange(len(bags), dtype=np.int32), -(-frames // len(bags)))[:frames]
    floor = rng.uniform(60, 140, size=(frames, 1, 1, 3))
    images = floor + rng.normal(0, 8, size=(frames, height, width, 3))
    labels = np.zeros((frames, positions, ranges), np.uint8)
    mask = rng.random((frames, positions, ranges)) > 0.1
    has_obstacle = rng.random(frames) < 0.85
    nearest = rng.integers(0, positions, frames)
    column = rng.integers(0, ranges, frames)
    band = width // ranges
    for i in np.flatnonzero(has_obstacle):
        k0, r = nearest[i], column[i]
        closeness = 1.0 - k0 / max(positions - 1, 1)        # 1 = right in front
        bottom = int(height * (0.45 + 0.55 * closeness))
        top = max(0, bottom - int(height * (0.15 + 0.35 * closeness)))
        colour = (40, 60, 220) if bags[bag_index[i]].split == "test" else (220, 50, 40)
        images[i, top:bottom, r * band:(r + 1) * band] = colour
        labels[i, k0:, r] = 1
        mask[i, k0 + 2:, :] = False
    span = np.deg2rad(58.0)
    meta = DatasetMeta(
        distances=np.linspace(0.0, 3.0, positions), range_edges=np.linspace(span / 2, -span / 2, ranges + 1),
        threshold=1.0, tolerances=(0.1, 0.15, 0.17), params_hash="synthetic",
        bag_names=[f"bag_{b}" for b in range(len(bags))], bag_hashes=[f"hash_{b}" for b in range(len(bags))],
        bag_families=[b.family for b in bags], bag_splits=[b.split for b in bags],
        bag_groups=[b.group for b in bags],
    )
    stamp = np.arange(frames, dtype=np.float64) * 0.1
    write_dataset(Path(path), np.clip(images, 0, 255).astype(np.uint8), labels, mask, bag_index, stamp,
                  np.zeros((frames, 3)), meta, chunk_frames=chunk_frames)
    return Path(path)
