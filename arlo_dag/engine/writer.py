"""Store writes that do not stall the next stage, and that never fail a run.

A stage's output is serialised at once (so what is written is the output as the stage returned it),
then :meth:`PendingWrites.put` hands the bytes to one background thread per process, which commits the
entry with :meth:`Store.put` (files in a temporary directory, fsynced, renamed into place: a failed or
killed write never leaves a readable partial entry) while the next stage runs.  The writes of a process
go through that one thread in submission order, so an upstream entry is committed before the entries
that refer to its dataset.  A run waits for its own pending writes before it returns
(:meth:`PendingWrites.wait`), and then enforces the store's size cap from a fresh look at the store.

An entry that cannot be written (the disk is full even after the size cap made room, the store became
read-only...: a :class:`CacheError` from :meth:`Store.put`) is left out, as ccache carries on uncached:
the stage's result is returned all the same, nothing of the write stays behind, and the run ends with
an :class:`EntriesNotStoredWarning` naming each entry not stored (a write made at once, as a Dask stage
task makes it, warns at once).  A later run computes those stages again.  After each entry committed,
the size cap is enforced when this process's estimate of the store's size says so
(:func:`arlo_dag.engine.store_cap.after_write`).
"""

import threading
import warnings
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor, wait
from typing import TYPE_CHECKING, Any, Protocol

from arlo_dag.core.errors import CacheError
from arlo_dag.core.session import current_session
from arlo_dag.engine import store_cap

if TYPE_CHECKING:
    Failed = tuple[str, str, str]  # (key, stage label, reason) of an entry not stored
    from arlo_dag.engine.cache import Store

__all__ = ["PendingWrites", "EntriesNotStoredWarning", "not_stored"]

_STATE = current_session().memo("engine.writer.state", kind="state", lock=threading.Lock(), pool=None, not_stored=[])  # process state, never part of a cache key




class Releasable(Protocol):
    """What a write releases once it is done: a :class:`~arlo_dag.engine.lease.Lease`, a point's write."""

    def release(self) -> None:
        """Release it (idempotent)."""


class EntriesNotStoredWarning(UserWarning):
    """Stage outputs could not be written to the store: the run went on with them, uncached."""


def not_stored() -> list["Failed"]:
    """``[(key, stage label, reason)]`` of every entry this process could not write (what benchmarks and
    tests read; the warnings say the same)."""
    with _STATE["lock"]:
        return list(_STATE["not_stored"])


def _pool() -> ThreadPoolExecutor:
    with _STATE["lock"]:
        if _STATE["pool"] is None:
            _STATE["pool"] = ThreadPoolExecutor(max_workers=1, thread_name_prefix="arlo-store-writer")
        pool: ThreadPoolExecutor = _STATE["pool"]
        return pool


def _describe(store: "Store", failed: list["Failed"]) -> str:
    names = "; ".join(f"{stage or '?'} ({key[:12]})" for key, stage, _ in failed)
    reason = failed[0][2]
    return (f"{len(failed)} entr{'y' if len(failed) == 1 else 'ies'} could not be written to the store "
            f"{store.root!r} and {'was' if len(failed) == 1 else 'were'} not stored: {names}. The run's results "
            f"are complete; a later run computes {'it' if len(failed) == 1 else 'them'} again. First error: {reason}")


def _commit(store: "Store", key: str, files: Mapping[str, bytes], meta: Mapping[str, Any] | None,
            lease: Releasable | None, durable: bool = True) -> "Failed | None":
    """Write one entry; returns ``(key, stage, reason)`` when it could not be stored, else None."""
    committed = False
    try:
        try:
            if durable:
                store.put(key, files, meta=meta)
            else:  # not fsynced (budget points)
                store.put(key, files, meta=meta, durable=False)
        except CacheError as exc:
            failed = (key, str((meta or {}).get("stage", "")), str(exc))
            with _STATE["lock"]:
                _STATE["not_stored"].append(failed)
            return failed
        committed = True
    finally:
        if lease is not None:
            lease.release()
        if committed:  # after the lease: a run waiting for this entry goes on meanwhile
            _enforce_cap(store, sum(len(b) for b in files.values()))
    return None


def _enforce_cap(store: "Store", n_bytes: int | None) -> None:
    """After a write of ``n_bytes`` (None: at the end of a run, which looks at the store again)."""
    try:
        store_cap.after_write(store, n_bytes) if n_bytes is not None else store_cap.after_run(store)
    except (CacheError, OSError) as exc:  # the cap is housekeeping: it never fails a run
        warnings.warn(f"The size cap of the store {store.root!r} could not be enforced: {exc}", RuntimeWarning,
                      stacklevel=2)


class PendingWrites:
    """The background writes of one run.

    Args:
        background (bool, True): False writes at once, in the caller's thread (what a Dask stage task
            does: its worker may be shut down as soon as the task returns).
    """

    def __init__(self, background: bool = True) -> None:
        self.background = background
        self._futures: list[Future["Failed | None"]] = []
        self._store: Store | None = None

    def put(self, store: "Store", key: str, files: Mapping[str, bytes], meta: Mapping[str, Any] | None,
            lease: Releasable | None = None, durable: bool = True) -> None:
        """Commit ``files`` under ``key`` (now, or in the background); ``lease`` is released afterwards;
        ``durable=False``: without fsync (see :meth:`Store.put`)."""
        if not self.background:
            failed = _commit(store, key, files, meta, lease, durable)
            if failed is not None:
                warnings.warn(_describe(store, [failed]), EntriesNotStoredWarning, stacklevel=2)
            return
        self._store = store
        self._futures.append(_pool().submit(_commit, store, key, files, meta, lease, durable))

    def wait(self, raise_errors: bool = True) -> None:
        """Block until every write of this run is done; warn once, naming them, about entries that could
        not be stored; raise the first other error (unless told not to)."""
        futures, self._futures = self._futures, []
        store = self._store
        if not futures or store is None:
            return
        wait(futures)
        failed = [r for f in futures if f.exception() is None and (r := f.result()) is not None]
        if failed:
            warnings.warn(_describe(store, failed), EntriesNotStoredWarning, stacklevel=2)
        if len(failed) < len(futures):  # the end of a run that wrote: the cap, from a fresh look at the store
            _enforce_cap(store, None)
        if raise_errors:
            for f in futures:
                exc = f.exception()
                if exc is not None:
                    raise exc
