"""Bags as bytes, for workers that share no file system with the stage (a Ray cluster): a finished bag
folder read into its files' bytes, and those bytes written back as the same folder, atomically like
`writer.write_bag` (under `.<name>.partial/`, renamed to `<name>` only once complete)."""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from pathlib import Path, PurePosixPath

from pipeline.bags.writer import _staging_dir
from pipeline.runtime.errors import BagError


def bag_files(path: Path) -> dict[str, bytes]:
    """Every file of a finished bag folder by its path inside it, in name order."""
    path = Path(path)
    return {file.relative_to(path).as_posix(): file.read_bytes()
            for file in sorted(path.rglob("*")) if file.is_file()}


def write_bag_files(path: Path, files: Mapping[str, bytes]) -> None:
    """The bag folder `bag_files` read, written at `path` with the same bytes; a killed writer leaves only
    a staging folder, which `writer.clean_partial_bags` removes."""
    path = Path(path)
    if path.exists():
        raise BagError(path, "exists already; bags are never overwritten")
    for name in files:
        if PurePosixPath(name).is_absolute() or ".." in PurePosixPath(name).parts:
            raise BagError(path, f"file {name!r} would lie outside the bag folder")
    staging = _staging_dir(path)
    shutil.rmtree(staging, ignore_errors=True)  # left by a writer that was killed
    inner = staging / path.name
    try:
        inner.mkdir(parents=True)
        for name, data in files.items():
            (inner / name).parent.mkdir(parents=True, exist_ok=True)
            (inner / name).write_bytes(data)
        inner.rename(path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
