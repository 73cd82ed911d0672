"""Leases in a local store: identical work computed once across concurrent runs.

Before a stage runs on a miss, its runner takes the lease ``<root>/leases/<key[:2]>/<key>`` (a file
created with ``O_EXCL``, holding ``host pid``).  Another run that misses the same key meanwhile finds
the lease taken and waits for the entry instead of computing it too; the holder releases the lease
once the entry is committed (or the write skipped, or the stage failed).  Two trials on two Dask
workers that need the same data-generation stage therefore run it once.

A lease never decides what is served: the waiter loads the entry through the usual checked read, and
when there is none after the lease is gone (the holder failed, or skipped storing) it computes
itself.  A lease whose holder died is broken: at once when the holder was a process of this host that
no longer exists, else when its file has not been refreshed (a heartbeat thread touches held leases
every ``HEARTBEAT_S``) for ``STALE_S`` seconds.  Stores other than a local directory take no lease
(:func:`acquire` always succeeds there): object stores have no atomic create.

The size cap (:mod:`arlo_dag.engine.store_cap`) never evicts a key whose lease is held (:func:`held`),
and takes the lease named ``eviction`` so that one process at a time evicts from a local store.
"""

import os
import socket
import threading
import time
from typing import TYPE_CHECKING

from arlo_dag.core.session import current_session

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store

__all__ = ["Lease", "acquire", "wait_released", "held", "is_held", "STALE_S", "HEARTBEAT_S"]

STALE_S = 60.0
HEARTBEAT_S = 5.0
_HOST = socket.gethostname()
_HELD = current_session().memo("engine.lease.held", kind="state")  # path -> Lease, for the heartbeat (process state, never part of a cache key)
_STATE = current_session().memo("engine.lease.state", kind="state", lock=threading.Lock(), heart=None)


def _is_local(store: "Store") -> bool:
    return store.is_local


def _path(store: "Store", key: str) -> str:
    return store.aux_path("leases", key[:2], key)


class Lease:
    """A held lease (or, for a non-local store, a stand-in that holds nothing); :meth:`release` is idempotent.


    Args:
        path (str | None): the lease file (None: the stand-in).
    """

    def __init__(self, path: str | None) -> None:
        self.path = path

    def release(self) -> None:
        """Remove the lease file (once; a file already gone is no error) and stop its heartbeat."""
        if self.path is None:
            return
        with _STATE["lock"]:
            _HELD.pop(self.path, None)
        try:
            os.remove(self.path)
        except FileNotFoundError:
            pass
        self.path = None


def _heartbeat() -> None:
    while True:
        time.sleep(HEARTBEAT_S)
        with _STATE["lock"]:
            paths = list(_HELD)
        for p in paths:
            try:
                os.utime(p)
            except OSError:
                pass


def _start_heartbeat() -> None:
    with _STATE["lock"]:
        heart = _STATE["heart"]
        if heart is None or not heart.is_alive():
            _STATE["heart"] = threading.Thread(target=_heartbeat, name="arlo-lease-heartbeat", daemon=True)
            _STATE["heart"].start()


def acquire(store: "Store", key: str) -> Lease | None:
    """Take the lease of ``key`` (a cache key, or a name such as ``'eviction'``) in ``store``: a :class:`Lease`,
    or None when another run holds it (and it is not stale)."""
    if not _is_local(store):
        return Lease(None)
    path = _path(store, key)
    for _ in range(3):
        try:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            if not _break_if_stale(path):
                return None
            continue
        except OSError:
            return Lease(None)  # a store we cannot take leases in: compute as before
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(f"{_HOST} {os.getpid()}\n")
        except OSError:  # a full disk: no lease (computed as without one), and no empty lease file left
            try:
                os.remove(path)
            except OSError:
                pass
            return Lease(None)
        lease = Lease(path)
        with _STATE["lock"]:
            _HELD[path] = lease
        _start_heartbeat()
        return lease
    return None


def _holder_dead(path: str) -> bool:
    try:
        with open(path) as fh:
            host, pid = fh.read().split()
        if host != _HOST:
            return False
        os.kill(int(pid), 0)
        return False
    except ProcessLookupError:
        return True
    except (OSError, ValueError):
        return False  # unreadable or being written: judge by age


def _break_if_stale(path: str) -> bool:
    """Remove the lease at ``path`` when its holder is gone; True when it was removed (or already gone)."""
    try:
        age = time.time() - os.stat(path).st_mtime
    except FileNotFoundError:
        return True
    if age > STALE_S or _holder_dead(path):
        try:
            os.remove(path)
        except FileNotFoundError:
            pass
        return True
    return False


def _live(path: str) -> bool:
    """True when the lease file at ``path`` exists and is neither stale nor held by a dead process."""
    try:
        age = time.time() - os.stat(path).st_mtime
    except FileNotFoundError:
        return False
    return age <= STALE_S and not _holder_dead(path)


def is_held(store: "Store", key: str) -> bool:
    """True when a live lease of ``key`` exists (always False on a store that takes no leases)."""
    return _is_local(store) and _live(_path(store, key))


def held(store: "Store") -> set[str]:
    """The keys whose lease is held now (the empty set on a store that takes no leases)."""
    if not _is_local(store):
        return set()
    root = store.aux_path("leases")
    out: set[str] = set()
    try:
        subdirs = os.listdir(root)
    except OSError:
        return out
    for sub in subdirs:
        try:
            names = os.listdir(os.path.join(root, sub))
        except OSError:
            continue
        out.update(n for n in names if _live(os.path.join(root, sub, n)))
    return out


def wait_released(store: "Store", key: str, poll: float = 0.02, max_poll: float = 0.5) -> float:
    """Wait until the lease of ``key`` is released or found stale (and broken); returns the seconds waited.

    Args:
        store (Store): the store.
        key (str): the lease's key.
        poll (float, 0.02): the first pause between looks, in seconds, growing by half each look...
        max_poll (float, 0.5): ...up to this.
    """
    if not _is_local(store):
        return 0.0
    path = _path(store, key)
    start = time.perf_counter()
    delay = poll
    while os.path.exists(path) and not _break_if_stale(path):
        time.sleep(delay)
        delay = min(max_poll, delay * 1.5)
    return time.perf_counter() - start
