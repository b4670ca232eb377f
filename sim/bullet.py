"""The one place that imports PyBullet, with its C-level banners silenced (stages own stdout)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_fds(fds: tuple[int, ...] = (1, 2)) -> Iterator[None]:
    """Send the fds to /dev/null; C stdio is flushed before they come back, so its buffer goes too.

    Python exceptions still propagate; only text printed by the C extension is lost.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)
        for fd, copy in zip(fds, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


with quiet_fds():
    import pybullet

p = pybullet


def connect(gui: bool = False) -> int:
    """A new physics client (DIRECT, or GUI for watching); its id must be passed to every call."""
    with quiet_fds((1,)):
        return p.connect(p.GUI if gui else p.DIRECT)
