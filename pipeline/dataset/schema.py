"""The dataset contract between `extract` and `train`/`evaluate`: the HDF5 layout, its version and
one reader that validates it.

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
`bag_names`, `bag_hashes` (sha256 of the recorded messages, `bagio.content_hash`), `bag_families`,
`bag_splits` (values of `SPLITS`).
"""

from __future__ import annotations

import errno
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from pipeline.runtime.atomic import publish, remove_stale_temps, temp_path
from pipeline.runtime.errors import SchemaError

SCHEMA_VERSION = 1
SPLITS = ("train", "val", "test")
FRAME_FIELDS = ("images", "labels", "mask", "bag_index", "stamp", "pose")
REQUIRED_ATTRS = (
    "schema_version", "distances", "range_edges", "threshold", "tolerances", "params_hash",
    "bag_names", "bag_hashes", "bag_families", "bag_splits",
)


class LabelGrid:
    """The (P, R) label grid's shape from `distances` (P,) and `range_edges` (R+1,): shared by the
    dataset, the model file and the export, which all carry both."""

    distances: np.ndarray
    range_edges: np.ndarray

    @property
    def positions(self) -> int:
        return len(self.distances)

    @property
    def ranges(self) -> int:
        return len(self.range_edges) - 1


@dataclass
class DatasetMeta(LabelGrid):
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


def write_dataset(
    path: Path,
    images: np.ndarray,
    labels: np.ndarray,
    mask: np.ndarray,
    bag_index: np.ndarray,
    stamp: np.ndarray,
    pose: np.ndarray,
    meta: DatasetMeta,
) -> None:
    """Write a dataset atomically (temporary name, then rename) after validating it."""
    _validate_arrays(path, images, labels, mask, bag_index, stamp, pose, meta)
    with DatasetWriter(path, images.shape[1:3], meta.positions, meta.ranges) as writer:
        writer.append(images, labels, mask, bag_index, stamp, pose)
        writer.finish(meta)


class DatasetWriter:
    """Writes a dataset batch by batch (e.g. one bag at a time, so memory stays bounded) into a
    temporary file of its own (`pipeline.runtime.atomic`: two extracts at once do not collide); `finish(meta)`
    adds the attributes and renames it into place. Leaving the `with` block without `finish` (an
    error) removes the temporary file; a finished dataset already in place is never touched. A write
    that fails (disk full) is one OSError naming the dataset."""

    FLUSH_FRAMES = 2048  # batches are gathered to this many frames: one HDF5 write per field, not per bag

    def __init__(self, path: Path, image_size: tuple[int, int], positions: int, ranges: int) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(self.path)  # of writers that were killed: a temporary name is never reused
        self._tmp = temp_path(self.path)
        try:
            self._stream = _GuardedFile(self._tmp)
        except OSError as exc:  # named after the dataset, not the temporary name
            raise OSError(exc.errno, exc.strerror, str(self.path)) from exc
        try:
            with self._writing():
                self._file = h5py.File(self._stream, "w")
                self._create_datasets(image_size, positions, ranges)
        except BaseException:
            self._discard()
            raise
        self._pending: dict[str, list[np.ndarray]] = {name: [] for name in self._layout}
        self._pending_frames = 0

    def _create_datasets(self, image_size: tuple[int, int], positions: int, ranges: int) -> None:
        self._bags_seen = -1
        height, width = image_size
        self._layout: dict[str, tuple[tuple[int, ...], type]] = {
            "images": ((height, width, 3), np.uint8), "labels": ((positions, ranges), np.uint8),
            "mask": ((positions, ranges), np.bool_), "bag_index": ((), np.int32),
            "stamp": ((), np.float64), "pose": ((3,), np.float64),
        }
        self._datasets: dict[str, h5py.Dataset] = {}
        for name, (shape, dtype) in self._layout.items():
            # Camera frames are stored raw: rendered or real images barely compress (ratio ~0.9 with
            # sensor noise) and gzip would take longer than the rest of extraction, and train reads them.
            compressed = name != "images"
            self._datasets[name] = self._file.create_dataset(
                name, shape=(0, *shape), maxshape=(None, *shape), dtype=dtype, chunks=(256, *shape),
                compression="gzip" if compressed else None, compression_opts=4 if compressed else None,
                shuffle=compressed)

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        self._discard()

    def _discard(self) -> None:
        """Close and remove the temporary file: still there only when finish() was not reached."""
        try:
            file = getattr(self, "_file", None)
            if file is not None and file.id.valid:
                file.close()
        except Exception:  # the file is thrown away; the error that led here is the one to report
            pass
        finally:
            self._stream.close()
            self._tmp.unlink(missing_ok=True)

    @contextmanager
    def _writing(self) -> Iterator[None]:
        """Around h5py calls that write: a failed write (kept by the guard) or an error HDF5 raises
        about the file becomes one OSError naming the dataset, e.g. `data/dataset.h5: No space left
        on device`, instead of h5py's RuntimeError."""
        try:
            yield
        except (OSError, RuntimeError) as exc:
            raise self._os_error(exc) from exc
        if self._stream.error is not None:
            raise self._os_error(self._stream.error)

    def _os_error(self, exc: BaseException) -> OSError:
        cause = self._stream.error or exc
        if isinstance(cause, OSError) and cause.errno is not None:
            return OSError(cause.errno, cause.strerror or str(cause), str(self.path))
        first_line = (str(cause).strip().splitlines() or [type(cause).__name__])[0]
        return OSError(errno.EIO, f"HDF5 could not write the dataset ({first_line})", str(self.path))

    def append(self, images: np.ndarray, labels: np.ndarray, mask: np.ndarray, bag_index: np.ndarray,
               stamp: np.ndarray, pose: np.ndarray) -> None:
        """Add frames; shapes and dtypes are checked against the file's."""
        batch = {"images": images, "labels": labels, "mask": mask, "bag_index": bag_index,
                 "stamp": stamp, "pose": pose}
        n = len(images)
        for name, array in batch.items():
            shape, dtype = self._layout[name]
            if array.dtype != dtype or array.shape[1:] != shape or len(array) != n:
                raise SchemaError(self.path, f"batch of {array.dtype.name} {array.shape} does not fit "
                                  f"{np.dtype(dtype).name} (N, {', '.join(map(str, shape))}) with {n} rows",
                                  field=name)
        if np.any(labels > 1):
            raise SchemaError(self.path, "labels must be 0 or 1", field="labels")
        if n and bag_index.min() < 0:
            raise SchemaError(self.path, "negative bag index", field="bag_index")
        for name, array in batch.items():
            self._pending[name].append(array)
        self._pending_frames += n
        if n:
            self._bags_seen = max(self._bags_seen, int(bag_index.max()))
        if self._pending_frames >= self.FLUSH_FRAMES:
            with self._writing():
                self._flush()

    def _flush(self) -> None:
        for name, arrays in self._pending.items():
            if arrays:
                target = self._datasets[name]
                start = target.shape[0]
                target.resize(start + self._pending_frames, axis=0)
                target[start:] = np.concatenate(arrays)
                arrays.clear()
        self._pending_frames = 0

    def finish(self, meta: DatasetMeta) -> None:
        """Write the attributes and move the file into place."""
        with self._writing():
            self._flush()
        f = self._file
        if f["labels"].shape[1:] != (meta.positions, meta.ranges):
            raise SchemaError(self.path, f"labels {f['labels'].shape[1:]} but meta has "
                              f"{meta.positions} distances and {meta.ranges} ranges", field="labels")
        _validate_meta(self.path, meta)
        if self._bags_seen >= len(meta.bag_names):
            raise SchemaError(self.path, f"bag index outside 0..{len(meta.bag_names) - 1}", field="bag_index")
        with self._writing():
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["distances"] = np.asarray(meta.distances, dtype=np.float64)
            f.attrs["range_edges"] = np.asarray(meta.range_edges, dtype=np.float64)
            f.attrs["threshold"] = float(meta.threshold)
            f.attrs["tolerances"] = np.asarray(meta.tolerances, dtype=np.float64)
            f.attrs["params_hash"] = meta.params_hash
            for key in ("bag_names", "bag_hashes", "bag_families", "bag_splits"):
                f.attrs[key] = np.array(getattr(meta, key), dtype=h5py.string_dtype())
            for key, value in meta.extra.items():
                f.attrs[f"extra_{key}"] = value
            f.close()  # HDF5 writes most of the file here, from its caches
        self._stream.close()
        publish(self._tmp, self.path)


class _GuardedFile:
    """The temporary file as HDF5 writes it (h5py's `fileobj` driver). HDF5 does not recover from a
    failed write: its cache stays dirty, every close fails again and the library crashes when the
    interpreter exits (a segfault after the traceback). So the first OSError (disk full, I/O error)
    is kept in `error` and later writes are dropped: HDF5 can close, and the writer reports the
    error and removes the file, which is useless by then."""

    def __init__(self, path: Path) -> None:
        self._raw = open(path, "xb+", buffering=0)  # noqa: SIM115 - closed by close()
        self.error: OSError | None = None

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data).cast("B")
        if self.error is None:
            try:
                written = 0
                while written < len(view):  # a raw write may write less than asked
                    written += self._raw.write(view[written:]) or 0
            except OSError as exc:
                self.error = exc
        return len(view)

    def truncate(self, size: int | None = None) -> int:
        if self.error is None:
            try:
                return self._raw.truncate(size)
            except OSError as exc:
                self.error = exc
        return self._raw.tell() if size is None else size

    def read(self, size: int = -1) -> bytes:
        return self._raw.read(size)

    def readinto(self, buffer: bytearray | memoryview) -> int:
        return self._raw.readinto(buffer) or 0

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._raw.seek(offset, whence)

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        """Nothing is buffered here (unbuffered raw file)."""

    def close(self) -> None:
        self._raw.close()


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
            tolerances=tuple(float(t) for t in f.attrs["tolerances"]),
            params_hash=str(f.attrs["params_hash"]),
            **{key: [_text(v) for v in f.attrs[key]] for key in
               ("bag_names", "bag_hashes", "bag_families", "bag_splits")},
            extra={k[len("extra_"):]: _text(v) for k, v in f.attrs.items() if k.startswith("extra_")},
        )
    _validate_arrays(path, meta=meta, **arrays)
    return Dataset(path=path, meta=meta, **arrays)


def _read_field(path: Path, f: h5py.File, name: str) -> np.ndarray:
    try:
        return f[name][()]
    except OSError as exc:  # a truncated file opens, then fails on the chunks it lost
        raise SchemaError(path, f"cannot be read, the file is truncated or damaged ({exc})",
                          field=name) from None


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _validate_arrays(
    path: Path,
    images: np.ndarray,
    labels: np.ndarray,
    mask: np.ndarray,
    bag_index: np.ndarray,
    stamp: np.ndarray,
    pose: np.ndarray,
    meta: DatasetMeta,
) -> None:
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
    _validate_meta(path, meta)
    n_bags = len(meta.bag_names)
    if n and (bag_index.min() < 0 or bag_index.max() >= n_bags):
        raise SchemaError(path, f"bag index outside 0..{n_bags - 1}", field="bag_index")
    if np.any(labels > 1):
        raise SchemaError(path, "labels must be 0 or 1", field="labels")


def _validate_meta(path: Path, meta: DatasetMeta) -> None:
    n_bags = len(meta.bag_names)
    for key in ("bag_hashes", "bag_families", "bag_splits"):
        if len(getattr(meta, key)) != n_bags:
            raise SchemaError(path, f"{len(getattr(meta, key))} entries for {n_bags} bags", field=key)
    unknown_splits = set(meta.bag_splits) - set(SPLITS)
    if unknown_splits:
        raise SchemaError(path, f"unknown splits {sorted(unknown_splits)}", field="bag_splits")
