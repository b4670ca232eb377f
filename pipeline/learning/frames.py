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
PAIR_TOLERANCE_S = 0.06  # s: an earlier view further than this from the wanted time is no pair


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


def previous_frames(bag_index: np.ndarray, stamp: np.ndarray, gap_s: float, tolerance_s: float) -> np.ndarray:
    """For each frame, the position of its bag's frame taken `gap_s` earlier (the nearest within
    `tolerance_s`), or its own position where its bag has none (the first frames of a run): the
    network then sees a still scene, as at the start of a drive."""
    n = len(stamp)
    if n == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort((stamp, bag_index))
    bags, times = bag_index[order], stamp[order]
    first = np.searchsorted(bags, bags, side="left")
    since = times - times[first]  # seconds since the bag's first frame held here
    span = float(since.max()) + gap_s + 1.0  # one bag's keys never reach the next bag's
    key = bags.astype(np.float64) * span + since
    target = key - gap_s
    after = np.clip(np.searchsorted(key, target), 0, n - 1)
    before = np.clip(after - 1, 0, n - 1)
    pick = np.where(np.abs(key[before] - target) < np.abs(key[after] - target), before, after)
    ok = (bags[pick] == bags) & (np.abs(times[pick] - (times - gap_s)) <= tolerance_s)
    pick = np.where(ok, pick, np.arange(n))
    out = np.empty(n, np.int64)
    out[order] = order[pick]
    return out


@dataclass
class Frames:
    """Images uint8 (N, H, W, 3), labels uint8 and mask bool (N, P, R), all on the training device;
    `previous` (N,), where set, the position of each frame's earlier view, stacked behind it as three
    more channels."""

    images: Tensor
    labels: Tensor
    mask: Tensor
    previous: Tensor | None = None

    @classmethod
    def from_arrays(cls, arrays: tuple[np.ndarray, np.ndarray, np.ndarray], device: torch.device,
                    previous: np.ndarray | None = None) -> Frames:
        """From images, labels and mask as a dataset reader returns them."""
        tensors = [torch.from_numpy(a).to(device) for a in arrays]
        return cls(*tensors, previous=None if previous is None else torch.from_numpy(previous).to(device))

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """(H, W, C) of one network input: 3 channels, 6 with the earlier view."""
        _, height, width, channels = self.images.shape
        return height, width, channels * (1 if self.previous is None else 2)

    def inputs(self, index: Tensor) -> Tensor:
        """The network inputs uint8 (B, H, W, C) of the frames `index`."""
        if self.previous is None:
            return self.images[index]
        return torch.cat([self.images[index], self.images[self.previous[index]]], dim=-1)

    def batch(self, index: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Inputs uint8 (B, H, W, C), labels and mask of the frames `index`."""
        return self.inputs(index), self.labels[index], self.mask[index]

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
                  notify: Callable[[str], None], frame_gap_s: float | None = None) -> TrainingData:
    """The train and val frames (file rows) of `reader`'s dataset, in memory when their images fit in
    `limit_mib` (never the test split's), else the val frames in memory and the train split streamed
    (`streams`); `notify` hears one line when it streams."""
    frame_bytes = int(np.prod(reader.frame_shape))
    held = np.sort(np.concatenate([train_rows, val_rows]))
    mib = len(held) * frame_bytes / 2**20
    if not streams(stream_mode, mib, limit_mib, reader.path):
        previous = None
        if frame_gap_s is not None:
            index = reader.index
            previous = previous_frames(index.bag_index[held], index.stamp[held], frame_gap_s,
                                       PAIR_TOLERANCE_S)
        frames = Frames.from_arrays(reader.read(held), device, previous)
        train_idx, val_idx = (torch.from_numpy(np.searchsorted(held, rows)).to(device)
                              for rows in (train_rows, val_rows))
        mean, std = channel_stats(frames.image_blocks(train_idx))
        return TrainingData(frames, val_idx, mean, std, streamed=False,
                            batches=lambda g: MemoryBatches(frames, train_idx, batch_size, g))
    if frame_gap_s is not None:
        raise ConfigError(f"{reader.path}: two stacked frames (model.input_frames=2) need the train and val "
                          "images in memory; streaming reads chunks apart")
    why = (f"the train and val images need {mib:.0f} MiB, more than train.max_dataset_mib={limit_mib:g}"
           if mib > limit_mib else "train.stream=always")
    notify(f"train: {reader.path}: {why}; streaming the train split in chunks of {reader.chunk_frames} "
           f"frames through a shuffle buffer of {buffer_chunks} chunks")
    split = StreamedSplit(reader, train_rows, device)
    mean, std = channel_stats(split.image_blocks())
    val = Frames.from_arrays(reader.read(np.sort(val_rows)), device)
    return TrainingData(val, torch.arange(len(val_rows), device=device), mean, std, streamed=True,
                        batches=lambda g: StreamingBatches(split, batch_size, buffer_chunks, g))
