"""The dataset contract between `extract` and `train`/`evaluate`: the HDF5 layout, its version, its
validation and one reader (the writer is `pipeline.dataset.writer`).

Layout of `data/dataset.h5` (schema version `SCHEMA_VERSION`):

- `images`    uint8 (N, H, W, 3), RGB
- `labels`    uint8 (N, P, R): 1 = an obstacle within `threshold` in range r at distance d_k
- `mask`      bool  (N, P, R): False = unknown label (odometry could not place that distance)
- `bag_index` int32 (N,): row of the frame's bag in the `bag_*` attributes
- `stamp`     float64 (N,): camera stamp, seconds
- `pose`      float64 (N, 3): odometry x, y (m), yaw (rad)

Attributes: `schema_version`, `distances` (P,) m, `range_edges` (R+1,) rad in column order
(column 0 is the leftmost range, so edges decrease: angles are counter-clockwise positive),
`threshold` m, `tolerances` (forward m, lateral m, heading rad), `params_hash`, and per bag
`bag_names`, `bag_hashes` (sha256 of the recorded messages, `bags.names.content_hash`), `bag_families`,
`bag_splits` (values of `SPLITS`) and `bag_groups` (the world or recording session a bag belongs to,
`extraction.splits.bag_group`; all bags of a group share one split).

The frame fields are stored in chunks of rows (`extract.chunk_frames` frames each), the unit training
streams when the dataset is larger than memory; readers accept any HDF5 layout (a contiguous file too),
so the layout is no part of the version.

Version 2 added `bag_groups`: a version 1 file was split by bag, so worlds could straddle train and val.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, cast

import h5py
import numpy as np

from pipeline.runtime.errors import SchemaError
from sim.grid import GridShape

SCHEMA_VERSION = 2
SPLITS = ("train", "val", "test")
FRAME_FIELDS = ("images", "labels", "mask", "bag_index", "stamp", "pose")
BAG_FIELDS = ("bag_names", "bag_hashes", "bag_families", "bag_splits", "bag_groups")  # one entry per bag
REQUIRED_ATTRS = ("schema_version", "distances", "range_edges", "threshold", "tolerances", "params_hash",
                  *BAG_FIELDS)


@dataclass
class DatasetMeta(GridShape):
    """Everything in the file that is not per frame."""

    distances: np.ndarray
    range_edges: np.ndarray
    threshold: float
    tolerances: tuple[float, float, float]
    params_hash: str
    bag_names: list[str]
    bag_hashes: list[str]
    bag_families: list[str]
    bag_splits: list[str]
    bag_groups: list[str]
    extra: dict[str, str] = field(default_factory=dict)


@dataclass
class DatasetIndex:
    """A validated dataset's attributes and small per-frame fields, in memory (fields as in the module
    docstring); `rows` are the file rows of these frames (all of them, or those of the splits read)."""

    path: Path
    rows: np.ndarray
    bag_index: np.ndarray
    stamp: np.ndarray
    pose: np.ndarray
    meta: DatasetMeta

    def __len__(self) -> int:
        return len(self.rows)

    def split_indices(self, split: str) -> np.ndarray:
        """Frame indices of one split ("train", "val" or "test")."""
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
        bag_is_in = np.array([s == split for s in self.meta.bag_splits], dtype=bool)
        return np.flatnonzero(bag_is_in[self.bag_index]) if len(bag_is_in) else np.zeros(0, int)

    def frame_groups(self, indices: np.ndarray) -> np.ndarray:
        """The group (world, recording session) of each frame in `indices`, as the group's name."""
        return np.asarray(self.meta.bag_groups, dtype=object)[self.bag_index[indices]]


@dataclass
class Dataset(DatasetIndex):
    """A validated dataset with its images, labels and mask loaded in memory."""

    images: np.ndarray
    labels: np.ndarray
    mask: np.ndarray


def open_dataset_file(path: Path) -> h5py.File:
    """The dataset file opened read-only; a missing or unreadable (truncated, foreign) file is a
    SchemaError naming it, never h5py's OSError."""
    path = Path(path)
    if not path.exists():
        raise SchemaError(path, "dataset not found; run the extract stage first")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise SchemaError(path, f"not a readable HDF5 file ({exc})") from None


class DatasetReader:
    """A dataset opened and validated without reading its frames: `index` holds the attributes and the
    small per-frame fields; images, labels and mask are read by rows on demand (`read`), so a dataset
    larger than memory can be streamed. Use as a context manager (it holds the file open).

    Any HDF5 layout reads: extract writes chunks of `extract.chunk_frames` rows, and `chunk_frames` is
    the file's own row chunk of `images` (a contiguous file from another writer reads in blocks of
    `CONTIGUOUS_BLOCK_FRAMES`), the unit a streaming reader should ask for."""

    CONTIGUOUS_BLOCK_FRAMES = 256

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._file = open_dataset_file(self.path)
        try:
            self.index = self._read_index()
        except BaseException:
            self._file.close()
            raise
        chunks = self._file["images"].chunks
        self.chunk_frames = int(chunks[0]) if chunks else self.CONTIGUOUS_BLOCK_FRAMES

    def __enter__(self) -> DatasetReader:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """(H, W, 3) of one image."""
        return cast("tuple[int, int, int]", tuple(self._file["images"].shape[1:]))

    @property
    def images_mib(self) -> float:
        """What all the images take in memory."""
        return int(np.prod(self._file["images"].shape)) / 2**20

    def _read_index(self) -> DatasetIndex:
        path, f = self.path, self._file
        version = f.attrs.get("schema_version")
        if version is None:
            raise SchemaError(path, "no schema version; not a dataset written by pipeline.extract",
                              field="schema_version")
        if int(version) != SCHEMA_VERSION:
            raise SchemaError(path, f"schema version {int(version)}, this code reads version "
                              f"{SCHEMA_VERSION}; re-run the extract stage", field="schema_version")
        for name in FRAME_FIELDS:
            if name not in f or not isinstance(f[name], h5py.Dataset):
                raise SchemaError(path, "missing dataset", field=name)
        for name in REQUIRED_ATTRS:
            if name not in f.attrs:
                raise SchemaError(path, "missing attribute", field=name)
        meta = DatasetMeta(
            distances=np.asarray(f.attrs["distances"], dtype=np.float64),
            range_edges=np.asarray(f.attrs["range_edges"], dtype=np.float64),
            threshold=float(f.attrs["threshold"]),
            tolerances=cast("tuple[float, float, float]", tuple(float(t) for t in f.attrs["tolerances"])),
            params_hash=str(f.attrs["params_hash"]),
            **{key: [_text(v) for v in f.attrs[key]] for key in BAG_FIELDS},
            extra={k[len("extra_"):]: _text(v) for k, v in f.attrs.items() if k.startswith("extra_")},
        )
        validate_layout(path, {name: f[name] for name in FRAME_FIELDS}, meta)
        small = {name: self._rows(name, 0, len(f[name])) for name in ("bag_index", "stamp", "pose")}
        validate_bag_index(path, small["bag_index"], meta)
        return DatasetIndex(path=path, rows=np.arange(len(f["images"])), meta=meta, **small)

    def _rows(self, name: str, start: int, stop: int) -> np.ndarray:
        try:
            return self._file[name][start:stop]
        except OSError as exc:  # a truncated or damaged file opens, then fails on the chunks it lost
            raise SchemaError(self.path, f"rows {start}..{stop - 1} cannot be read, the file is truncated "
                              f"or damaged ({exc})", field=name) from None

    def read(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Images, labels and mask of the increasing file `rows`, read one contiguous run at a time;
        labels other than 0 or 1 are a SchemaError, never a label."""
        rows = np.asarray(rows, dtype=np.int64)
        runs = np.split(rows, np.flatnonzero(np.diff(rows) != 1) + 1) if len(rows) else [rows]
        fields = []
        for name in ("images", "labels", "mask"):
            parts = [self._rows(name, int(run[0]), int(run[-1]) + 1) if len(run) else self._rows(name, 0, 0)
                     for run in runs]
            fields.append(np.concatenate(parts) if len(parts) != 1 else parts[0])
        images, labels, mask = fields
        check_labels(self.path, labels, rows)
        return images, labels, mask


def read_dataset(path: Path, splits: tuple[str, ...] | None = None) -> Dataset:
    """Open and validate a dataset; a file of another version or shape raises SchemaError. With
    `splits`, only the frames of those splits are read (`rows` says which file rows they are)."""
    with DatasetReader(path) as reader:
        index = reader.index
        keep = (np.arange(len(index)) if splits is None
                else np.sort(np.concatenate([index.split_indices(s) for s in splits])))
        images, labels, mask = reader.read(index.rows[keep])
    return Dataset(path=index.path, rows=index.rows[keep], bag_index=index.bag_index[keep],
                   stamp=index.stamp[keep], pose=index.pose[keep], meta=index.meta,
                   images=images, labels=labels, mask=mask)


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def validate_arrays(
    path: Path,
    images: np.ndarray,
    labels: np.ndarray,
    mask: np.ndarray,
    bag_index: np.ndarray,
    stamp: np.ndarray,
    pose: np.ndarray,
    meta: DatasetMeta,
) -> None:
    """Raise SchemaError unless the frame arrays and `meta` fit the layout and each other."""
    validate_layout(path, {"images": images, "labels": labels, "mask": mask, "bag_index": bag_index,
                           "stamp": stamp, "pose": pose}, meta)
    validate_bag_index(path, bag_index, meta)
    check_labels(path, labels)


class _Shaped(Protocol):
    """An array or an HDF5 dataset: what the layout check looks at, without the values."""

    @property
    def shape(self) -> tuple[int, ...]: ...
    @property
    def dtype(self) -> np.dtype[Any]: ...


def validate_layout(path: Path, fields: Mapping[str, _Shaped], meta: DatasetMeta) -> None:
    """Raise SchemaError unless the frame fields' dtypes and shapes fit the layout, `meta` and each other."""
    p, r = meta.positions, meta.ranges
    expected = {
        "images": (np.uint8, 4), "labels": (np.uint8, 3), "mask": (np.bool_, 3),
        "bag_index": (np.int32, 1), "stamp": (np.float64, 1), "pose": (np.float64, 2),
    }
    n = fields["images"].shape[0] if fields["images"].shape else 0
    for name, (dtype, ndim) in expected.items():
        array = fields[name]
        if array.dtype != dtype or len(array.shape) != ndim:
            raise SchemaError(path, f"expected {np.dtype(dtype).name} with {ndim} dims, found "
                              f"{array.dtype.name} with shape {array.shape}", field=name)
        if array.shape[0] != n:
            raise SchemaError(path, f"{array.shape[0]} rows, but images has {n}", field=name)
    if fields["images"].shape[-1] != 3:
        raise SchemaError(path, f"expected RGB (last dim 3), found shape {fields['images'].shape}",
                          field="images")
    for name in ("labels", "mask"):
        if fields[name].shape[1:] != (p, r):
            raise SchemaError(path, f"expected (N, {p}, {r}) from distances/range_edges, found "
                              f"{fields[name].shape}", field=name)
    if fields["pose"].shape[1:] != (3,):
        raise SchemaError(path, f"expected (N, 3), found {fields['pose'].shape}", field="pose")
    validate_meta(path, meta)


def validate_bag_index(path: Path, bag_index: np.ndarray, meta: DatasetMeta) -> None:
    n_bags = len(meta.bag_names)
    if len(bag_index) and (bag_index.min() < 0 or bag_index.max() >= n_bags):
        raise SchemaError(path, f"bag index outside 0..{n_bags - 1}", field="bag_index")


def check_labels(path: Path, labels: np.ndarray, rows: np.ndarray | None = None) -> None:
    """Labels are 0 or 1; any other value (a damaged file) is refused, naming the first bad file row."""
    if not len(labels):
        return
    bad = np.flatnonzero((labels > 1).reshape(len(labels), -1).any(axis=1))
    if len(bad):
        row = int(bad[0] if rows is None else rows[bad[0]])
        raise SchemaError(path, f"labels must be 0 or 1 (row {row} is not)", field="labels")


def validate_meta(path: Path, meta: DatasetMeta) -> None:
    """Raise SchemaError unless every per-bag list has one entry per bag, the splits are `SPLITS` and
    no group (world, recording session) has bags in two splits."""
    n_bags = len(meta.bag_names)
    for key in BAG_FIELDS[1:]:
        if len(getattr(meta, key)) != n_bags:
            raise SchemaError(path, f"{len(getattr(meta, key))} entries for {n_bags} bags", field=key)
    unknown_splits = set(meta.bag_splits) - set(SPLITS)
    if unknown_splits:
        raise SchemaError(path, f"unknown splits {sorted(unknown_splits)}", field="bag_splits")
    split_of: dict[str, str] = {}
    for name, group, split in zip(meta.bag_names, meta.bag_groups, meta.bag_splits, strict=True):
        if split_of.setdefault(group, split) != split:
            raise SchemaError(path, f"group {group!r} is in both {split_of[group]} and {split} "
                              f"(bag {name!r}): a world must lie in one split", field="bag_groups")
