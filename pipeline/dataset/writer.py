"""Writing `data/dataset.h5` (layout in `pipeline.dataset.schema`): batch by batch into a temporary file
that is renamed into place when finished, a full disk reported as one OSError naming the dataset."""

from __future__ import annotations

import errno
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from pipeline.dataset.schema import BAG_FIELDS, SCHEMA_VERSION, DatasetMeta, validate_arrays, validate_meta
from pipeline.runtime.atomic import publish, remove_stale_temps, temp_path
from pipeline.runtime.errors import SchemaError


def write_dataset(
    path: Path,
    images: np.ndarray,
    labels: np.ndarray,
    mask: np.ndarray,
    bag_index: np.ndarray,
    stamp: np.ndarray,
    pose: np.ndarray,
    meta: DatasetMeta,
    *,
    chunk_frames: int,
) -> None:
    """Write a dataset atomically (temporary name, then rename) after validating it."""
    validate_arrays(path, images, labels, mask, bag_index, stamp, pose, meta)
    with DatasetWriter(path, images.shape[1:3], meta.positions, meta.ranges,
                       chunk_frames=chunk_frames) as writer:
        writer.append(images, labels, mask, bag_index, stamp, pose)
        writer.finish(meta)


class DatasetWriter:
    """Writes a dataset batch by batch (e.g. one bag at a time, so memory stays bounded) into a
    temporary file of its own (`pipeline.runtime.atomic`: two extracts at once do not collide); `finish(meta)`
    adds the attributes and renames it into place. Leaving the `with` block without `finish` (an
    error) removes the temporary file; a finished dataset already in place is never touched. A write
    that fails (disk full) is one OSError naming the dataset. Every field is stored in chunks of
    `chunk_frames` rows (`extract.chunk_frames`): the unit a training larger than memory streams."""

    FLUSH_FRAMES = 2048  # batches are gathered to this many frames: one HDF5 write per field, not per bag

    def __init__(self, path: Path, image_size: tuple[int, int], positions: int, ranges: int, *,
                 chunk_frames: int) -> None:
        if chunk_frames < 1:
            raise ValueError(f"chunk_frames must be >= 1, got {chunk_frames}")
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
                self._create_datasets(image_size, positions, ranges, chunk_frames)
        except BaseException:
            self._discard()
            raise
        self._pending: dict[str, list[np.ndarray]] = {name: [] for name in self._layout}
        self._pending_frames = 0

    def _create_datasets(self, image_size: tuple[int, int], positions: int, ranges: int,
                         chunk_frames: int) -> None:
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
                name, shape=(0, *shape), maxshape=(None, *shape), dtype=dtype, chunks=(chunk_frames, *shape),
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
        validate_meta(self.path, meta)
        if self._bags_seen >= len(meta.bag_names):
            raise SchemaError(self.path, f"bag index outside 0..{len(meta.bag_names) - 1}", field="bag_index")
        with self._writing():
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["distances"] = np.asarray(meta.distances, dtype=np.float64)
            f.attrs["range_edges"] = np.asarray(meta.range_edges, dtype=np.float64)
            f.attrs["threshold"] = float(meta.threshold)
            f.attrs["tolerances"] = np.asarray(meta.tolerances, dtype=np.float64)
            f.attrs["params_hash"] = meta.params_hash
            for key in BAG_FIELDS:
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
