"""Atomic file writes, shared by every stage: a file is written under a temporary name of its own and
renamed onto its final name only once complete, so a reader never sees half a file.

Each writer's temporary name carries its process id and a random token (`.<name>.<pid>-<token>.tmp`
next to the target), so two processes writing the same file at once never share, lock or remove each
other's temporary file; the last rename wins, and either result is a whole file. Temporary files of
writers that were killed (their process is gone) are removed by the next writer of the same file.
"""

from __future__ import annotations

import os
import re
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

TMP_SUFFIX = ".tmp"


def temp_path(path: Path, keep_suffix: bool = False) -> Path:
    """A fresh temporary name next to `path`, private to this process and this call; `keep_suffix`
    ends it in `path`'s suffix too, for writers that choose the format by it (OpenCV's video)."""
    path = Path(path)
    tail = path.suffix if keep_suffix else ""
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}{TMP_SUFFIX}{tail}")


def remove_stale_temps(path: Path) -> list[Path]:
    """Remove the temporary files of `path` whose writer no longer runs (killed or crashed), and the
    shared `.<name>.tmp` that earlier versions used; returns what was removed. Live writers' files
    are left alone."""
    path = Path(path)
    pattern = re.compile(rf"\.{re.escape(path.name)}\.(\d+)-[0-9a-f]+{re.escape(TMP_SUFFIX)}"
                         rf"({re.escape(path.suffix)})?")
    legacy = {f".{path.name}{TMP_SUFFIX}", f".{path.stem}{TMP_SUFFIX}{path.suffix}"}
    removed: list[Path] = []
    if not path.parent.is_dir():
        return removed
    for candidate in path.parent.iterdir():
        match = pattern.fullmatch(candidate.name)
        if (match and not _running(int(match.group(1)))) or candidate.name in legacy:
            candidate.unlink(missing_ok=True)
            removed.append(candidate)
    return removed


def publish(tmp: Path, path: Path) -> None:
    """Rename a finished temporary file onto `path` (atomic on one file system)."""
    try:
        Path(tmp).replace(path)
    except OSError:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextmanager
def naming_file(path: Path, *aliases: Path) -> Iterator[None]:
    """An OSError that names no file (a write to a full disk names none), or names one of `aliases` (a
    temporary name of `path`), is raised again naming `path`, the file the user knows, same errno."""
    try:
        yield
    except OSError as exc:
        if exc.errno is None or (exc.filename is not None and Path(exc.filename) not in aliases):
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc


@contextmanager
def atomic_path(path: Path, keep_suffix: bool = False) -> Iterator[Path]:
    """`with atomic_path(path) as tmp:` write `tmp`; it becomes `path` when the block ends normally
    and is removed when it raises. An OSError about the temporary file (disk full, permissions) names
    `path` (`naming_file`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path)
    tmp = temp_path(path, keep_suffix)
    try:
        with naming_file(path, tmp):
            yield tmp
            publish(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_figure(figure: Figure, path: Path, **savefig: Any) -> None:
    """Save a matplotlib figure atomically, in the format its name's suffix says."""
    path = Path(path)
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format=path.suffix.lstrip("."), **savefig)


def atomic_write_text(path: Path, text: str) -> None:
    """Write a text file atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True
