"""Store writes that do not stall the next stage (issue 11).

A stage's output is serialised at once (so what is written is the output as the stage returned it),
then :meth:`PendingWrites.put` hands the bytes to one background thread per process, which commits the
entry with :meth:`Store.put` (files in a temporary directory, fsynced, renamed into place: a failed or
killed write never leaves a readable partial entry) while the next stage runs.  The writes of a process
go through that one thread in submission order, so an upstream entry is committed before the entries
that refer to its dataset.  A run waits for its own pending writes before it returns
(:meth:`PendingWrites.wait`), which raises the first write error (a :class:`CacheError`) as a
synchronous write would have.
"""

import threading
import time
from concurrent.futures import ThreadPoolExecutor, wait

from arlo_dag.engine.store_policy import note_write
from arlo_dag.identity.code_identity import MemoDict

__all__ = ["PendingWrites"]

_STATE = MemoDict(lock=threading.Lock(), pool=None)  # process state, never part of a cache key


def _pool():
    with _STATE["lock"]:
        if _STATE["pool"] is None:
            _STATE["pool"] = ThreadPoolExecutor(max_workers=1, thread_name_prefix="arlo-store-writer")
        return _STATE["pool"]


def _commit(store, key, files, meta, lease, durable=True):
    try:
        t = time.perf_counter()
        if durable:
            store.put(key, files, meta=meta)
            note_write(store, sum(len(b) for b in files.values()), time.perf_counter() - t)
        else:  # not fsynced (budget points): not what the store policy's bandwidth estimate is about
            store.put(key, files, meta=meta, durable=False)
    finally:
        if lease is not None:
            lease.release()


class PendingWrites:
    """The background writes of one run.

    Args:
        background (bool, True): False writes at once, in the caller's thread (what a Dask stage task
            does: its worker may be shut down as soon as the task returns).
    """

    def __init__(self, background=True):
        self.background = background
        self._futures = []

    def put(self, store, key, files, meta, lease=None, durable=True):
        """Commit ``files`` under ``key`` (now, or in the background); ``lease`` is released afterwards;
        ``durable=False``: without fsync (see :meth:`Store.put`)."""
        if not self.background:
            _commit(store, key, files, meta, lease, durable)
            return
        self._futures.append(_pool().submit(_commit, store, key, files, meta, lease, durable))

    def wait(self, raise_errors=True):
        """Block until every write of this run is committed; raise the first error (unless told not to)."""
        futures, self._futures = self._futures, []
        if not futures:
            return
        wait(futures)
        if raise_errors:
            for f in futures:
                exc = f.exception()
                if exc is not None:
                    raise exc
