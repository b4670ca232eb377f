"""Where training batches come from: the train and val frames held in memory as uint8 tensors, random
batches by index, the choice between memory and streaming (`pipeline.learning.streaming`), and the train
split's per-channel normalization."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch import Tensor

from pipeline.dataset.schema import DatasetReader
from pipeline.learning.streaming import StreamedSplit, StreamingBatches
from pipeline.runtime.errors import ConfigError

STATS_CHUNK = 2048  # frames converted to float at a time, so statistics never need a float copy of all
STREAM_MODES = ("auto", "always", "never")


def streams(mode: str, images_mib: float, limit_mib: float, path: object) -> bool:
    """Whether training streams the train split from the file: `always`, or `auto` when the images it
    would hold exceed `train.max_dataset_mib`; `never` refuses such a dataset instead."""
    if mode == "never" and images_mib > limit_mib:
        raise ConfigError(f"{path}: images need {images_mib:.0f} MiB in memory, more than "
                          f"train.max_dataset_mib={limit_mib:g}, and train.stream=never; stream it "
                          "(train.stream=auto) or raise the limit if the machine has the RAM")
    return mode == "always" or (mode == "auto" and images_mib > limit_mib)


class BatchSource(Protocol):
    """Endless uint8 batches (images (B, H, W, 3), labels, mask) of the train split on one device."""

    @property
    def frame_shape(self) -> tuple[int, int, int]: ...
    @property
    def device(self) -> torch.device: ...
    def next(self) -> tuple[Tensor, Tensor, Tensor]: ...


@dataclass
class Frames:
    """Images uint8 (N, H, W, 3), labels uint8 and mask bool (N, P, R), all on the training device."""

    images: Tensor
    labels: Tensor
    mask: Tensor

    @classmethod
    def from_arrays(cls, arrays: tuple[np.ndarray, np.ndarray, np.ndarray], device: torch.device) -> Frames:
        """From images, labels and mask as a dataset reader returns them."""
        return cls(*(torch.from_numpy(a).to(device) for a in arrays))

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """(H, W, 3) of one frame."""
        _, height, width, channels = self.images.shape
        return height, width, channels

    def batch(self, index: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Images uint8 (B, H, W, 3), labels and mask of the frames `index`."""
        return self.images[index], self.labels[index], self.mask[index]

    def image_blocks(self, indices: Tensor) -> Iterable[Tensor]:
        """The images of `indices`, a bounded block at a time (for `channel_stats`)."""
        starts = range(0, len(indices), STATS_CHUNK)
        return (self.images[indices[start:start + STATS_CHUNK]] for start in starts)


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


class MemoryBatches:
    """Batches of the frames `indices` of `frames`, drawn by a `BatchSampler`."""

    def __init__(self, frames: Frames, indices: Tensor, batch_size: int, generator: torch.Generator) -> None:
        self.frames, self.sampler = frames, BatchSampler(indices, batch_size, generator)

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return self.frames.frame_shape

    @property
    def device(self) -> torch.device:
        return self.frames.images.device

    def next(self) -> tuple[Tensor, Tensor, Tensor]:
        return self.frames.batch(self.sampler.next())


def channel_stats(blocks: Iterable[Tensor]) -> tuple[list[float], list[float]]:
    """Per-channel mean and std (0..255 units) of uint8 image blocks (n, H, W, 3), accumulated in float64."""
    total = squares = None
    count = 0
    for block in blocks:
        chunk = block.double()
        if total is None or squares is None:
            total, squares = (torch.zeros(3, dtype=torch.float64, device=block.device) for _ in range(2))
        total += chunk.sum(dim=(0, 1, 2))
        squares += (chunk**2).sum(dim=(0, 1, 2))
        count += block.shape[0] * block.shape[1] * block.shape[2]
    if total is None or squares is None or count == 0:
        raise ValueError("channel statistics of no frames")
    mean = total / count
    std = (squares / count - mean**2).clamp(min=1.0).sqrt()  # a flat channel must not divide by ~0
    return mean.tolist(), std.tolist()


@dataclass
class TrainingData:
    """What training reads: the val frames in memory, the train split's normalization, and its batches
    (`batches(generator)`: a fresh source per network, drawing from that network's generator)."""

    val: Frames
    val_idx: Tensor
    mean: list[float]
    std: list[float]
    streamed: bool
    batches: Callable[[torch.Generator], BatchSource]


def training_data(reader: DatasetReader, train_rows: np.ndarray, val_rows: np.ndarray, batch_size: int,
                  stream_mode: str, limit_mib: float, buffer_chunks: int, device: torch.device,
                  notify: Callable[[str], None]) -> TrainingData:
    """The train and val frames (file rows) of `reader`'s dataset, in memory when their images fit in
    `limit_mib` (never the test split's), else the val frames in memory and the train split streamed
    (`streams`); `notify` hears one line when it streams."""
    frame_bytes = int(np.prod(reader.frame_shape))
    held = np.sort(np.concatenate([train_rows, val_rows]))
    mib = len(held) * frame_bytes / 2**20
    if not streams(stream_mode, mib, limit_mib, reader.path):
        frames = Frames.from_arrays(reader.read(held), device)
        train_idx, val_idx = (torch.from_numpy(np.searchsorted(held, rows)).to(device)
                              for rows in (train_rows, val_rows))
        mean, std = channel_stats(frames.image_blocks(train_idx))
        return TrainingData(frames, val_idx, mean, std, streamed=False,
                            batches=lambda g: MemoryBatches(frames, train_idx, batch_size, g))
    why = (f"the train and val images need {mib:.0f} MiB, more than train.max_dataset_mib={limit_mib:g}"
           if mib > limit_mib else "train.stream=always")
    notify(f"train: {reader.path}: {why}; streaming the train split in chunks of {reader.chunk_frames} "
           f"frames through a shuffle buffer of {buffer_chunks} chunks")
    split = StreamedSplit(reader, train_rows, device)
    mean, std = channel_stats(split.image_blocks())
    val = Frames.from_arrays(reader.read(np.sort(val_rows)), device)
    return TrainingData(val, torch.arange(len(val_rows), device=device), mean, std, streamed=True,
                        batches=lambda g: StreamingBatches(split, batch_size, buffer_chunks, g))
