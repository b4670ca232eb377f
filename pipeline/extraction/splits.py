"""Splits by bag: which bags are train, val and test, and the world family a bag was recorded in."""

from __future__ import annotations

import numpy as np


def assign_splits(families: list[str], heldout_family: str | None, val_fraction: float, seed: int
                  ) -> list[str]:
    """Split by bag: the held-out family is `test`; of the others a seeded `val_fraction` is `val`
    (at least one when there are two or more), the rest `train`."""
    splits = ["test" if heldout_family is not None and f == heldout_family else "train" for f in families]
    pool = [i for i, s in enumerate(splits) if s == "train"]
    n_val = round(val_fraction * len(pool))
    if len(pool) >= 2 and val_fraction > 0:
        n_val = min(max(n_val, 1), len(pool) - 1)
    for i in np.random.default_rng(seed).permutation(pool)[:n_val]:
        splits[int(i)] = "val"
    return splits


def bag_family(metadata: dict[str, str]) -> str:
    """The world family a bag was recorded in; bags from outside the simulator have no metadata."""
    return metadata.get("family", "unknown-family" if metadata else "real")
