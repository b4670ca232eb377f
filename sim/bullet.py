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


IDLE_CLIENTS = 4  # DIRECT clients kept per process for reuse; more released at once are disconnected
_idle: list[tuple[int, int]] = []  # (process id, client): reset, waiting for the next `connect`


def connect(gui: bool = False) -> int:
    """A physics client (DIRECT, or GUI for watching); its id must be passed to every call. A DIRECT
    client `release`d earlier by this process is reused: a connection costs 25 ms, a reset 1 ms."""
    if not gui:
        pid = os.getpid()
        while _idle:
            owner, client = _idle.pop()
            if owner == pid and p.isConnected(physicsClientId=client):  # a forked child makes its own
                return client
    with quiet_fds((1,)):
        return p.connect(p.GUI if gui else p.DIRECT)


def release(client: int) -> None:
    """Done with a client from `connect`: a DIRECT one is emptied (`resetSimulation`: bodies, shapes and
    textures go, ids count from 0 again) and kept for the next `connect`; a GUI one is disconnected."""
    info = p.getConnectionInfo(physicsClientId=client)
    if info["isConnected"] and info["connectionMethod"] == p.DIRECT and len(_idle) < IDLE_CLIENTS:
        p.resetSimulation(physicsClientId=client)
        _idle.append((os.getpid(), client))
    else:
        p.disconnect(physicsClientId=client)
