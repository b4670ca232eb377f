"""The dataset held in memory as uint8 tensors, random batches by index, and the train split's
per-channel normalization."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from pipeline.dataset.schema import Dataset, open_dataset_file
from pipeline.runtime.errors import ConfigError, SchemaError

STATS_CHUNK = 2048  # frames converted to float at a time, so statistics never need a float copy of all


def check_fits_in_memory(path: Path, limit_mib: float) -> None:
    """Refuse a dataset whose images exceed `train.max_dataset_mib` before reading it: training keeps
    every frame in memory and has no streaming fallback."""
    path = Path(path)
    with open_dataset_file(path) as f:
        if "images" not in f:
            raise SchemaError(path, "missing dataset", field="images")
        mib = int(np.prod(f["images"].shape)) / 2**20
    if mib > limit_mib:
        raise ConfigError(f"{path}: images need {mib:.0f} MiB in memory, more than train.max_dataset_mib="
                          f"{limit_mib:g}; the trainer holds the whole dataset in memory, raise the limit "
                          "if the machine has the RAM")


@dataclass
class Frames:
    """Images uint8 (N, H, W, 3), labels uint8 and mask bool (N, P, R), all on the training device."""

    images: Tensor
    labels: Tensor
    mask: Tensor

    @classmethod
    def from_dataset(cls, dataset: Dataset, device: torch.device) -> Frames:
        return cls(*(torch.from_numpy(a).to(device) for a in (dataset.images, dataset.labels, dataset.mask)))

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """(H, W, 3) of one frame."""
        _, height, width, channels = self.images.shape
        return height, width, channels

    def batch(self, index: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Images uint8 (B, H, W, 3), labels and mask of the frames `index`."""
        return self.images[index], self.labels[index], self.mask[index]


class BatchSampler:
    """Endless random batches of a split: a fresh permutation per pass, so each frame is seen once per
    pass whatever steps_per_epoch is."""

    def __init__(self, indices: Tensor, batch_size: int, generator: torch.Generator) -> None:
        self.indices, self.batch_size, self.generator = indices, batch_size, generator
        self._order = indices[:0]

    def next(self) -> Tensor:
        parts, need = [], self.batch_size
        while need > 0:
            if len(self._order) == 0:
                perm = torch.randperm(len(self.indices), generator=self.generator, device=self.indices.device)
                self._order = self.indices[perm]
            parts.append(self._order[:need])
            self._order = self._order[need:]
            need -= len(parts[-1])
        return torch.cat(parts)


def channel_stats(images: Tensor, indices: Tensor) -> tuple[list[float], list[float]]:
    """Per-channel mean and std (0..255 units) of the frames `indices`, accumulated in float64."""
    total = torch.zeros(3, dtype=torch.float64, device=images.device)
    squares = torch.zeros_like(total)
    for start in range(0, len(indices), STATS_CHUNK):
        chunk = images[indices[start:start + STATS_CHUNK]].double()
        total += chunk.sum(dim=(0, 1, 2))
        squares += (chunk**2).sum(dim=(0, 1, 2))
    count = len(indices) * images.shape[1] * images.shape[2]
    mean = total / count
    std = (squares / count - mean**2).clamp(min=1.0).sqrt()  # a flat channel must not divide by ~0
    return mean.tolist(), std.tolist()
