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

Version 2 added `bag_groups`: a version 1 file was split by bag, so worlds could straddle train and val.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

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
class Dataset:
    """A validated dataset, loaded in memory (fields as in the module docstring)."""

    path: Path
    images: np.ndarray
    labels: np.ndarray
    mask: np.ndarray
    bag_index: np.ndarray
    stamp: np.ndarray
    pose: np.ndarray
    meta: DatasetMeta

    def __len__(self) -> int:
        return len(self.images)

    def split_indices(self, split: str) -> np.ndarray:
        """Frame indices of one split ("train", "val" or "test")."""
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
        bag_is_in = np.array([s == split for s in self.meta.bag_splits], dtype=bool)
        return np.flatnonzero(bag_is_in[self.bag_index]) if len(bag_is_in) else np.zeros(0, int)

    def frame_groups(self, indices: np.ndarray) -> np.ndarray:
        """The group (world, recording session) of each frame in `indices`, as the group's name."""
        return np.asarray(self.meta.bag_groups, dtype=object)[self.bag_index[indices]]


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


def read_dataset(path: Path) -> Dataset:
    """Open and validate a dataset; a file of another version or shape raises SchemaError."""
    path = Path(path)
    with open_dataset_file(path) as f:
        version = f.attrs.get("schema_version")
        if version is None:
            raise SchemaError(path, "no schema version; not a dataset written by pipeline.extract",
                              field="schema_version")
        if int(version) != SCHEMA_VERSION:
            raise SchemaError(path, f"schema version {int(version)}, this code reads version "
                              f"{SCHEMA_VERSION}; re-run the extract stage", field="schema_version")
        for name in FRAME_FIELDS:
            if name not in f:
                raise SchemaError(path, "missing dataset", field=name)
        for name in REQUIRED_ATTRS:
            if name not in f.attrs:
                raise SchemaError(path, "missing attribute", field=name)
        arrays = {name: _read_field(path, f, name) for name in FRAME_FIELDS}
        meta = DatasetMeta(
            distances=np.asarray(f.attrs["distances"], dtype=np.float64),
            range_edges=np.asarray(f.attrs["range_edges"], dtype=np.float64),
            threshold=float(f.attrs["threshold"]),
            tolerances=cast("tuple[float, float, float]", tuple(float(t) for t in f.attrs["tolerances"])),
            params_hash=str(f.attrs["params_hash"]),
            **{key: [_text(v) for v in f.attrs[key]] for key in BAG_FIELDS},
            extra={k[len("extra_"):]: _text(v) for k, v in f.attrs.items() if k.startswith("extra_")},
        )
    validate_arrays(path, meta=meta, **arrays)
    return Dataset(path=path, meta=meta, **arrays)


def _read_field(path: Path, f: h5py.File, name: str) -> np.ndarray:
    try:
        return f[name][()]
    except OSError as exc:  # a truncated file opens, then fails on the chunks it lost
        raise SchemaError(path, f"cannot be read, the file is truncated or damaged ({exc})",
                          field=name) from None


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
    n = len(images)
    p, r = meta.positions, meta.ranges
    expected = {
        "images": (np.uint8, 4), "labels": (np.uint8, 3), "mask": (np.bool_, 3),
        "bag_index": (np.int32, 1), "stamp": (np.float64, 1), "pose": (np.float64, 2),
    }
    actual = {"images": images, "labels": labels, "mask": mask, "bag_index": bag_index,
              "stamp": stamp, "pose": pose}
    for name, (dtype, ndim) in expected.items():
        array = actual[name]
        if array.dtype != dtype or array.ndim != ndim:
            raise SchemaError(path, f"expected {np.dtype(dtype).name} with {ndim} dims, found "
                              f"{array.dtype.name} with shape {array.shape}", field=name)
        if len(array) != n:
            raise SchemaError(path, f"{len(array)} rows, but images has {n}", field=name)
    if images.shape[-1] != 3:
        raise SchemaError(path, f"expected RGB (last dim 3), found shape {images.shape}", field="images")
    for name in ("labels", "mask"):
        if actual[name].shape[1:] != (p, r):
            raise SchemaError(path, f"expected (N, {p}, {r}) from distances/range_edges, found "
                              f"{actual[name].shape}", field=name)
    if pose.shape[1:] != (3,):
        raise SchemaError(path, f"expected (N, 3), found {pose.shape}", field="pose")
    validate_meta(path, meta)
    n_bags = len(meta.bag_names)
    if n and (bag_index.min() < 0 or bag_index.max() >= n_bags):
        raise SchemaError(path, f"bag index outside 0..{n_bags - 1}", field="bag_index")
    if np.any(labels > 1):
        raise SchemaError(path, "labels must be 0 or 1", field="labels")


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
