"""Splits by world: the group a bag belongs to (its simulated world, or a real bag's recording session),
the world family a bag was recorded in, and which groups are train, val and test.

Frames of one world (or one recording session) look alike, so a world with a bag in train and another
in val would let val reward memorised surroundings: every group lies wholly in one split."""

from __future__ import annotations

import re
import zlib
from collections.abc import Sequence
from pathlib import PurePosixPath

import numpy as np

# rosbag record's stamp (2024-01-31-12-00-00) and ros2 bag record's (rosbag2_2024_01_31-12_00_00): a
# name ending in one has no split index, though it ends in digits
_RECORD_STAMP = re.compile(r"\d{4}[-_]\d{2}[-_]\d{2}-\d{2}[-_]\d{2}[-_]\d{2}$")
# the counter `rosbag record --split` and ros2 bag splitting append: _0, _12, -3
_SPLIT_INDEX = re.compile(r"[_-]\d+$")
_BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def bag_family(metadata: dict[str, str]) -> str:
    """The world family a bag was recorded in; bags from outside the simulator have no metadata."""
    return metadata.get("family", "unknown-family" if metadata else "real")


def session_name(name: str) -> str:
    """A real bag's recording session: its name (path under the input folder) without the bag suffix
    and without a trailing split index, so `office_run_0.bag` and `office_run_1.bag` are one session."""
    path = PurePosixPath(name)
    stem = path.name
    for suffix in _BAG_SUFFIXES:
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    if not _RECORD_STAMP.search(stem):
        stem = _SPLIT_INDEX.sub("", stem) or stem
    return str(path.with_name(stem)) if stem else str(path)


def bag_group(name: str, metadata: dict[str, str]) -> str:
    """The group a bag is split with, `<family>/<where>`: a simulated bag's world (its metadata's
    `world_seed`; a patrol loop's seed is its own world), else a metadata `session`, else the session
    its name gives (`session_name`). The family is part of it, so a group never spans two families."""
    family = bag_family(metadata)
    if "world_seed" in metadata:
        return f"{family}/world-{metadata['world_seed']}"
    return f"{family}/session-{metadata.get('session') or session_name(name)}"


def assign_splits(groups: Sequence[str], families: Sequence[str], heldout_family: str | None,
                  validation_family: str | None, val_fraction: float, seed: int) -> list[str]:
    """One split per bag, the same for every bag of a group. The held-out family is `test`, the
    validation family `val`; of every other family a seeded `val_fraction` of its groups is `val` (at
    least one when it has two or more groups, never all), the rest `train`.

    The groups are drawn in name order from a generator seeded by `seed` and the family's name: the
    split does not depend on the order the bags are listed in, and one family's draw not on the others'.
    """
    if len(groups) != len(families):
        raise ValueError(f"{len(groups)} groups for {len(families)} bags")
    split_of: dict[str, str] = {}
    pool: dict[str, set[str]] = {}
    for group, family in zip(groups, families, strict=True):
        if heldout_family is not None and family == heldout_family:
            split_of[group] = "test"
        elif validation_family is not None and family == validation_family:
            split_of[group] = "val"
        else:
            pool.setdefault(family, set()).add(group)
    for family, members in sorted(pool.items()):
        ordered = sorted(members)
        n_val = round(val_fraction * len(ordered))
        if len(ordered) >= 2 and val_fraction > 0:
            n_val = min(max(n_val, 1), len(ordered) - 1)
        rng = np.random.default_rng([seed, zlib.crc32(family.encode())])
        chosen = {ordered[int(i)] for i in rng.permutation(len(ordered))[:n_val]}
        split_of.update({g: "val" if g in chosen else "train" for g in ordered})
    return [split_of[g] for g in groups]
