"""Whether a stage's output is worth storing: stored whole, compressed, or skipped (issue 11).

An entry pays for itself when reading it back is cheaper than running the stage again.  The decision
is made from measured figures: the stage's compute seconds, the entry's bytes, the seconds it took to
serialise them (reading costs about as much again to deserialise) and the store's write and read
bandwidths (each completed write updates the write estimate of its store; reads are assumed at least
as fast).  A skipped output is simply not written: the next run misses it and recomputes, never a wrong
hit.  Small entries (below ``min_bytes``) are always stored: their cost is noise.

The decision is recorded on the stage's :class:`~arlo_dag.engine.executor.StageRecord` (``stored``):
``'stored'``, ``'compressed (3.2x)'`` or ``'skipped: 91 MiB, 0.40 s to compute vs 1.20 s to store+load'``.
"""

import time
import zlib

from arlo_dag.engine.outputs_io import ARTEFACTS, compress_artefacts
from arlo_dag.identity.code_identity import MemoDict

__all__ = ["StorePolicy", "DEFAULT_POLICY", "note_write"]

_MiB = 2**20
_WRITE_BPS = MemoDict()  # store root -> measured write bandwidth (bytes/s), a moving average; never part of a key


def note_write(store, n_bytes, seconds):
    """Record a completed write of ``n_bytes`` in ``seconds`` to ``store`` (large writes only count)."""
    if n_bytes < 256 * 1024 or seconds <= 0:
        return
    bps = n_bytes / seconds
    old = _WRITE_BPS.get(store.root)
    _WRITE_BPS[store.root] = bps if old is None else 0.7 * old + 0.3 * bps


class StorePolicy:
    """The store-or-skip decision.

    Args:
        min_bytes (int, 1 MiB): entries smaller than this are always stored whole.
        local_write_bps / local_read_bps (float, 200e6 / 800e6): bandwidths assumed for a local store
            until a write has been measured; remote_write_bps / remote_read_bps (float, 30e6 / 60e6): the
            same for other fsspec stores.
        compress_level (int, 1): zlib level of compressed entries.
        enabled (bool, True): False stores everything whole (the behaviour before issue 11).
    """

    def __init__(self, min_bytes=_MiB, local_write_bps=200e6, local_read_bps=800e6, remote_write_bps=30e6,
                 remote_read_bps=60e6, compress_level=1, enabled=True):
        self.min_bytes = int(min_bytes)
        self.local_write_bps, self.local_read_bps = float(local_write_bps), float(local_read_bps)
        self.remote_write_bps, self.remote_read_bps = float(remote_write_bps), float(remote_read_bps)
        self.compress_level = int(compress_level)
        self.enabled = bool(enabled)

    def __arlo_hash__(self):
        # how outputs are stored never changes what a stage computes: the thresholds are not part of any key
        return "StorePolicy"

    def bandwidths(self, store):
        """``(write, read)`` bytes/s for ``store``: the measured write bandwidth when there is one."""
        protocols = store.fs.protocol if isinstance(store.fs.protocol, tuple) else (store.fs.protocol,)
        local = "file" in protocols or "local" in protocols
        write = self.local_write_bps if local else self.remote_write_bps
        read = self.local_read_bps if local else self.remote_read_bps
        measured = _WRITE_BPS.get(store.root)
        if measured is not None:
            write = measured
            read = max(read, measured)
        return write, read

    def decide(self, store, files, compute_seconds, serialise_seconds):
        """``(files_to_write or None, decision)`` for an entry of ``files`` (see the module docstring).

        Args:
            store (Store): where it would go.
            files (dict[str, bytes]): the serialised entry.
            compute_seconds (float): what running the stage took.
            serialise_seconds (float): what serialising its output took.
        """
        size = sum(len(b) for b in files.values())
        if not self.enabled or size < self.min_bytes:
            return files, "stored"
        write, read = self.bandwidths(store)
        whole = 2 * serialise_seconds + size / write + size / read
        best, best_files, best_name = whole, files, "stored"
        packed = self._compressed(files, lambda c_seconds, c_size: 2 * serialise_seconds + c_seconds * 4 / 3
                                  + c_size / write + c_size / read < 0.8 * whole)
        if packed is not None:
            c_files, c_seconds = packed
            c_size = sum(len(b) for b in c_files.values())
            # compressing once, decompressing at each load (about a third of compressing with zlib)
            cost = 2 * serialise_seconds + c_seconds * 4 / 3 + c_size / write + c_size / read
            if cost < 0.8 * whole:
                best, best_files, best_name = cost, c_files, f"compressed ({size / max(c_size, 1):.1f}x)"
        if best > compute_seconds:
            return None, (f"skipped: {size / _MiB:.0f} MiB, {compute_seconds:.2f} s to compute vs {best:.2f} s to "
                          "store+load")
        return best_files, best_name

    def _compressed(self, files, worth):
        """``(compressed files, seconds)``, or None when a 1 MiB sample says it does not pay.

        The sample (the pickle's first MiB) is compressed and timed first; the whole entry is compressed
        only when it shrinks by a third and ``worth(estimated seconds, estimated bytes)`` says that
        compressing, writing and reading it would beat storing it whole (often not on a fast local disk:
        then no more time is spent on it).
        """
        blob = files.get(ARTEFACTS)
        if blob is None or len(blob) < self.min_bytes:
            return None
        sample = blob[:_MiB]
        t = time.perf_counter()
        ratio = len(zlib.compress(sample, self.compress_level)) / len(sample)
        scale = len(blob) / len(sample)
        if ratio > 0.67 or not worth((time.perf_counter() - t) * scale, ratio * len(blob)):
            return None
        t = time.perf_counter()
        out = compress_artefacts(files, self.compress_level)
        return out, time.perf_counter() - t


DEFAULT_POLICY = StorePolicy()
