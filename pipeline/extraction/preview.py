"""Which frames go into the extraction's preview figure: spread evenly over the bags, and within a bag
at the middle of equal parts of its frames."""

from __future__ import annotations

import numpy as np


def preview_counts(n_bags: int, n_frames: int) -> np.ndarray:
    """How many preview frames to take from each bag: spread evenly over the bags."""
    if n_bags == 0 or n_frames <= 0:
        return np.zeros(n_bags, dtype=int)
    picks = np.linspace(0, n_bags - 1, n_frames).round().astype(int)
    return np.bincount(picks, minlength=n_bags)


def preview_indices(n_frames: int, n_preview: int) -> np.ndarray:
    """The frames of one bag to preview: the middles of `n_preview` equal parts of its `n_frames`."""
    return ((np.arange(n_preview) + 0.5) * n_frames / max(n_preview, 1)).astype(int)
