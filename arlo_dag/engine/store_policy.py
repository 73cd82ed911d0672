"""Whether a stage's output is worth storing: stored, or skipped.

An entry pays for itself when reading it back is cheaper than running the stage again.  The decision
is made from measured figures: the stage's compute seconds, the entry's bytes as the store will write
them (its large files compressed: :mod:`arlo_dag.engine.store_codec`, whose ratio is estimated on a
1 MiB sample of each), the seconds it took to serialise them (reading costs about as much again to
deserialise), the seconds compressing and decompressing them take, and the store's write and read
bandwidths (each completed write updates the write estimate of its store; reads are assumed at least
as fast).  A skipped output is simply not written: the next run misses it and recomputes, never a wrong
hit.  Small entries (below ``min_bytes``) are always stored: their cost is noise.

The decision is recorded on the stage's :class:`~arlo_dag.engine.executor.StageRecord` (``stored``):
``'stored'``, ``'compressed (2.9x)'`` (the estimated ratio: the store compresses in the background
writer) or ``'skipped: 91 MiB, 0.40 s to compute vs 1.20 s to store+load'``.
"""

from collections.abc import Mapping
from typing import TYPE_CHECKING

from arlo_dag.core.session import current_session
from arlo_dag.engine import store_codec

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store

__all__ = ["StorePolicy", "DEFAULT_POLICY", "note_write"]

_MiB = 2**20
_WRITE_BPS = current_session().memo("engine.store_policy.write_bps", kind="state")  # store root -> measured write bandwidth (bytes/s), a moving average; never part of a key


def note_write(store: "Store", n_bytes: int, seconds: float) -> None:
    """Record a completed write of ``n_bytes`` in ``seconds`` to ``store`` (writes of 256 KiB or more only count)."""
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
        codec_bps (float, 150e6): raw bytes per second that the store's codec compresses and then
            decompresses (zstd level 1 took 0.57-1.34 s per 100 MB for both on pickled forests on a
            loaded 2-core VM: ``benchmarks/bench_store_codecs.py``).
        enabled (bool, True): False stores everything (never skips).
    """

    def __init__(self, min_bytes: int = _MiB, local_write_bps: float = 200e6, local_read_bps: float = 800e6,
                 remote_write_bps: float = 30e6, remote_read_bps: float = 60e6, codec_bps: float = 150e6,
                 enabled: bool = True) -> None:
        self.min_bytes = int(min_bytes)
        self.local_write_bps, self.local_read_bps = float(local_write_bps), float(local_read_bps)
        self.remote_write_bps, self.remote_read_bps = float(remote_write_bps), float(remote_read_bps)
        self.codec_bps = float(codec_bps)
        self.enabled = bool(enabled)

    def __arlo_hash__(self) -> str:
        # how outputs are stored never changes what a stage computes: the thresholds are not part of any key
        return "StorePolicy"

    def bandwidths(self, store: "Store") -> tuple[float, float]:
        """``(write, read)`` bytes/s for ``store``: the measured write bandwidth when there is one."""
        write = self.local_write_bps if store.is_local else self.remote_write_bps
        read = self.local_read_bps if store.is_local else self.remote_read_bps
        measured = _WRITE_BPS.get(store.root)
        if measured is not None:
            write = measured
            read = max(read, measured)
        return write, read

    def decide(self, store: "Store", files: Mapping[str, bytes], compute_seconds: float,
               serialise_seconds: float) -> tuple[Mapping[str, bytes] | None, str]:
        """``(files_to_write or None, decision)`` for an entry of ``files`` (see the module docstring).

        Args:
            store (Store): where it would go.
            files (dict[str, bytes]): the serialised entry (the store compresses what pays when it writes).
            compute_seconds (float): what running the stage took.
            serialise_seconds (float): what serialising its output took.
        """
        size = sum(len(b) for b in files.values())
        if not self.enabled or size < self.min_bytes:
            return files, "stored"
        write, read = self.bandwidths(store)
        stored, packed = store_codec.estimate(files)
        cost = 2 * serialise_seconds + packed / self.codec_bps + stored / write + stored / read
        if cost > compute_seconds:
            return None, (f"skipped: {size / _MiB:.0f} MiB, {compute_seconds:.2f} s to compute vs {cost:.2f} s to "
                          "store+load")
        return files, "stored" if not packed else f"compressed ({size / max(stored, 1):.1f}x)"


DEFAULT_POLICY = StorePolicy()
