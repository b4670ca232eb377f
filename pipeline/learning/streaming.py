"""The train split streamed from the dataset file, for a dataset larger than memory: the split read as
the file's chunks of rows, a fresh random chunk order per pass, and batches drawn at random from an
in-memory shuffle buffer of a few chunks that the stream refills. Each frame is drawn once per pass and
every draw comes from the one seeded generator, so the same seed gives the same batches."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np
import torch
from torch import Tensor

from pipeline.dataset.schema import DatasetReader

Fields = tuple[Tensor, Tensor, Tensor]  # images uint8 (n, H, W, 3), labels uint8 and mask bool (n, P, R)


class StreamedSplit:
    """The file rows of one split grouped by the file's chunk of rows, read a chunk at a time onto the
    training device (a damaged chunk is the reader's SchemaError naming the file and field)."""

    def __init__(self, reader: DatasetReader, rows: np.ndarray, device: torch.device) -> None:
        rows = np.sort(np.asarray(rows, dtype=np.int64))
        self.reader, self.device = reader, device
        chunk_of = rows // reader.chunk_frames
        self.chunks = np.split(rows, np.flatnonzero(np.diff(chunk_of)) + 1) if len(rows) else []
        self.frames = len(rows)

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return self.reader.frame_shape

    def read(self, chunk: int) -> Fields:
        images, labels, mask = self.reader.read(self.chunks[chunk])
        return _fields(torch.from_numpy(a).to(self.device) for a in (images, labels, mask))

    def image_blocks(self) -> Iterator[Tensor]:
        """The split's images a chunk at a time, in file order (one pass, e.g. for `channel_stats`); reads
        labels and masks too, so a damaged chunk is found before training starts."""
        return (self.read(chunk)[0] for chunk in range(len(self.chunks)))


class StreamingBatches:
    """Endless random batches of a `StreamedSplit` (a `BatchSource`). A pass streams the chunks in a fresh
    random order into a buffer of `buffer_chunks` chunks' worth of frames; each batch takes frames from
    random buffer slots, which the next frames of the stream refill. When the stream ends the buffer drains
    before the next pass begins, so each frame is drawn exactly once per pass; a batch may span two."""

    def __init__(self, split: StreamedSplit, batch_size: int, buffer_chunks: int,
                 generator: torch.Generator) -> None:
        self.split, self.batch_size, self.generator = split, batch_size, generator
        self.capacity = max(1, min(buffer_chunks * split.reader.chunk_frames, split.frames))
        self._slots: Fields | None = None  # allocated at the first fill; slots [0, count) hold frames
        self._count = 0
        self._order: list[int] = []         # chunks of this pass not yet read
        self._incoming: Fields | None = None  # the rest of the chunk being streamed in
        self._chunks_read = 0

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return self.split.frame_shape

    @property
    def device(self) -> torch.device:
        return self.split.device

    @property
    def chunks_read(self) -> int:
        return self._chunks_read

    def next(self) -> Fields:
        parts: list[Fields] = []
        need = self.batch_size
        while need > 0:
            if self._count == 0:
                self._start_pass()
            take = min(need, self._count)
            slots = self._slots
            assert slots is not None
            picked = torch.randperm(self._count, generator=self.generator, device=self.device)[:take]
            parts.append((slots[0][picked], slots[1][picked], slots[2][picked]))
            self._refill(picked)
            need -= take
        return _concat(parts)

    def _start_pass(self) -> None:
        if self.split.frames == 0:
            raise ValueError("streaming batches of a split with no frames")
        order = torch.randperm(len(self.split.chunks), generator=self.generator, device=self.device)
        self._order = order.tolist()
        incoming = self._take(self.capacity)
        if self._slots is None:
            shape = (self.capacity,)
            self._slots = _fields(torch.empty((*shape, *t.shape[1:]), dtype=t.dtype, device=self.device)
                                  for t in incoming)
        n = len(incoming[0])
        for slot, frames in zip(self._slots, incoming, strict=True):
            slot[:n] = frames
        self._count = n

    def _refill(self, picked: Tensor) -> None:
        """Put the stream's next frames into the slots just drawn; once the stream has ended, close the
        gaps with the last occupied slots instead, so slots [0, count) stay the occupied ones."""
        assert self._slots is not None
        incoming = self._take(len(picked))
        n = len(incoming[0])
        for slot, frames in zip(self._slots, incoming, strict=True):
            slot[picked[:n]] = frames
        holes = picked[n:]
        if len(holes) == 0:
            return
        count = self._count - len(holes)
        tail = torch.arange(count, self._count, device=self.device)
        movers = tail[~torch.isin(tail, holes)]
        targets = holes[holes < count]
        for slot in self._slots:
            slot[targets] = slot[movers]
        self._count = count

    def _take(self, n: int) -> Fields:
        """Up to `n` next frames of this pass's stream (fewer only where it ends)."""
        parts: list[Fields] = []
        have = 0
        while have < n:
            if self._incoming is None or len(self._incoming[0]) == 0:
                if not self._order:
                    break
                self._incoming = self.split.read(self._order.pop(0))
                self._chunks_read += 1
            rest = n - have
            parts.append(_fields(t[:rest] for t in self._incoming))
            self._incoming = _fields(t[rest:] for t in self._incoming)
            have += len(parts[-1][0])
        if not parts:  # the stream has ended: no frames, shaped like the buffer's
            assert self._slots is not None
            return _fields(t[:0] for t in self._slots)
        return _concat(parts)


def _fields(tensors: Iterable[Tensor]) -> Fields:
    images, labels, mask = tensors
    return images, labels, mask


def _concat(parts: list[Fields]) -> Fields:
    if len(parts) == 1:
        return parts[0]
    return _fields(torch.cat(field) for field in zip(*parts, strict=True))
