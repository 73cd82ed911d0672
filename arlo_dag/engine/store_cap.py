"""The size cap of a store, the way ccache's ``-M`` works: past it, the least recently used entries go.

**The cap.**  ``Store(max_size=...)`` (the CLI's ``run --cache-max-size``), else
``$ARLO_DAG_CACHE_MAX_SIZE``, else ``max_size`` in ``<root>/config.toml`` (the store's own settings, read
by every process and Dask worker that opens it, on S3 too), else :data:`DEFAULT_MAX_SIZE` (5 GiB).
Sizes as ccache writes them: ``'500M'``, ``'5G'`` (powers of 1000), ``'5GiB'`` (of 1024), bytes; ``0`` or
``'none'``: no cap.  What counts is the bytes of the entries' files as stored (compressed or not) and
of the store's own records (plan records, the observed-input index).

**When.**  After each entry a process writes, from what it knows: the total at its last look plus what
it wrote since (kept per process, :class:`_Ledger`).  It looks again (a listing of the store, reading
only manifests it has not seen) when that estimate passes the cap, every :data:`RESCAN_S` seconds once
it is past half of it, and at the end of a run that wrote (at most every :data:`RUN_RESCAN_S` seconds),
so that the entries of other processes and Dask workers, and the store's own records, count too.  Past
the cap, entries are evicted down to :data:`LOW_WATER` of it (so that not every write evicts).  The CLI
checks once more at the end of each run (:func:`enforce` with ``final=True``); ``cache gc --max-size
SIZE [--dry-run]`` evicts down to a size on demand.  A write that finds the disk full has room made
for it first (:func:`make_room`) and is tried once more.

**What goes first.**  Budget points (entries that only shorten a longer run: their metadata has a
``continuation`` section) before any other entry, each group least recently used first (the last
read or write: ``<root>/used/`` markers, touched without fsync).  Evicting the entry that holds a
dataset also evicts the entries that refer to it (they cannot be read without it), and its last use
is the latest of theirs.

**What never goes.**  Entries pinned (``cache pin``: a pipeline's entries, or one key), entries whose
key's lease is held (:mod:`arlo_dag.engine.lease`: being computed or written), and entries written
or read in the last :data:`GRACE_S` seconds (``Store.eviction_grace``): what a concurrent process or
Dask worker has just written or is reading.  Each is checked again just before its entry is removed.
A reader that still loses the race (it opened the manifest just before the removal) finds the entry
missing and recomputes it: never a partial entry, never a failed run.  One process evicts at a time
from a local store (the lease named ``eviction``); on S3 two processes may both evict, which can only
remove more than needed.  So the store can pass the cap by what was written in the last seconds, and
the final check of a run waits for those to age (at most :data:`GRACE_S`) when they are what keeps it
over.
"""

import threading
import time
from collections import defaultdict
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import CacheError
from arlo_dag.core.session import current_session
from arlo_dag.engine import cache_admin, lease

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.store_files import EntryInfo

__all__ = ["DEFAULT_MAX_SIZE", "MAX_SIZE_ENV", "CONFIG_FILE", "GRACE_S", "RESCAN_S", "LOW_WATER", "resolve_max_size",
           "read_config", "scan", "Inventory", "evict", "enforce", "make_room", "after_write", "after_run", "forget"]

DEFAULT_MAX_SIZE = 5 * 2**30
MAX_SIZE_ENV = "ARLO_DAG_CACHE_MAX_SIZE"
CONFIG_FILE = "config.toml"
GRACE_S = 10.0
RESCAN_S = 30.0
RUN_RESCAN_S = 5.0
LOW_WATER = 0.9
EVICTION_LEASE = "eviction"
_LEDGERS = current_session().memo("engine.store_cap.ledgers", kind="state", lock=threading.Lock(), by_store={})  # store identity -> _Ledger: process state, never hashed


# -- the cap ---------------------------------------------------------------------------------------------------
def _parse_toml(text: str) -> dict[str, Any]:
    """The settings in the TOML ``text`` (on Python 3.10, without tomllib: its flat ``key = value`` lines).

    Raises:
        ValueError: text that is not TOML.
    """
    try:
        import tomllib
    except ImportError:  # Python 3.10: the flat ``key = value`` lines this file holds
        out: dict[str, Any] = {}
        for line in text.splitlines():
            line = line.split("#", 1)[0].strip()
            if "=" in line and not line.startswith("["):
                name, value = (p.strip() for p in line.split("=", 1))
                value = value.strip("'\"") if value[:1] in "'\"" else value
                out[name] = int(value) if value.isdigit() else value
        return out
    return tomllib.loads(text)


def read_config(store: "Store") -> dict[str, Any]:
    """The settings in ``<root>/config.toml`` (``{}`` when there is none).

    Raises:
        CacheError: naming the file, when it is not valid TOML.
    """
    path = store.aux_path(CONFIG_FILE)
    try:
        with store.fs.open(path, "rb") as fh:
            text = fh.read().decode()
    except (FileNotFoundError, OSError):
        return {}
    try:
        config = _parse_toml(text)
    except ValueError as exc:  # tomllib.TOMLDecodeError is a ValueError
        raise CacheError(f"The store's settings {path!r} are not valid TOML: {exc}") from exc
    return config if isinstance(config, dict) else {}


def resolve_max_size(store: "Store") -> int | None:
    """The cap of ``store`` in bytes, or None for no cap (see the module docstring for where it comes from).

    Raises:
        CacheError: a setting that is not a size, naming where it was read.
    """
    import os

    raw = os.environ.get(MAX_SIZE_ENV, "").strip()
    if raw:
        return cache_admin.parse_size(raw, f"${MAX_SIZE_ENV}")
    config = read_config(store)
    if "max_size" in config:
        return cache_admin.parse_size(config["max_size"], f"max_size in {store.aux_path(CONFIG_FILE)}")
    return DEFAULT_MAX_SIZE


def _grace(store: "Store") -> float:
    grace = getattr(store, "eviction_grace", None)
    return GRACE_S if grace is None else float(grace)


# -- what the store holds --------------------------------------------------------------------------------------
class _Ledger:
    """What one process knows of a store's size: the total at its last scan plus its own writes since,
    and the manifests it has read (entries never change once committed)."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.estimate: int | None = None
        self.scanned = float("-inf")  # time.monotonic() of the last scan
        self.memo: dict[str, Any] = {}


def _ledger(store: "Store") -> _Ledger:
    with _LEDGERS["lock"]:
        led: _Ledger | None = _LEDGERS["by_store"].get(store._writable_id)
        if led is None:
            led = _LEDGERS["by_store"][store._writable_id] = _Ledger()
        return led


def forget(store: "Store") -> None:
    """Drop what this process knows of ``store`` (after it was cleared)."""
    with _LEDGERS["lock"]:
        _LEDGERS["by_store"].pop(store._writable_id, None)


class Inventory:
    """A look at a store: its entries (:class:`~arlo_dag.engine.cache.EntryInfo`, with kind and last use),
    the bytes of its own records (``aux``: ``{'plan records': n, 'observed index': n}``), its pins and
    the keys whose lease is held."""

    __slots__ = ("entries", "aux", "pins", "leased")

    def __init__(self, entries: list["EntryInfo"], aux: dict[str, int], pins: cache_admin.Pins,
                 leased: set[str]) -> None:
        self.entries, self.aux, self.pins, self.leased = entries, aux, pins, leased

    @property
    def total(self) -> int:
        """The bytes the cap counts: the entries' files as stored and the store's own records."""
        return sum(e.size for e in self.entries) + sum(self.aux.values())

    def by_kind(self) -> dict[str, tuple[int | None, int]]:
        """``{kind: (entries, bytes)}`` for the entry kinds present, then the store's own records (whose
        count is None)."""
        out: dict[str, tuple[int | None, int]] = {}
        for e in self.entries:
            n, size = out.get(e.kind, (0, 0))
            out[e.kind] = ((n or 0) + 1, size + e.size)
        order = {k: i for i, k in enumerate(cache_admin.KINDS)}
        ranked = dict(sorted(out.items(), key=lambda kv: (order.get(kv[0], len(order)), kv[0])))
        for kind, size in self.aux.items():
            if size:
                ranked[kind] = (None, size)
        return ranked


def scan(store: "Store") -> Inventory:
    """Look at ``store`` now (an :class:`Inventory`); this process's estimate of its size is updated."""
    led = _ledger(store)
    with led.lock:
        entries = store.entries(memo=led.memo)
        inv = Inventory(entries, cache_admin.aux_sizes(store), cache_admin.pins(store), lease.held(store))
        led.estimate, led.scanned = inv.total, time.monotonic()
    return inv


# -- eviction --------------------------------------------------------------------------------------------------
def _marker_age(store: "Store", key: str, now: float) -> float:
    """Seconds since ``key``'s used marker was touched (inf when it has none)."""
    try:
        info = store.fs.info(store._used_marker(key))
    except (FileNotFoundError, OSError):
        return float("inf")
    when = cache_admin.mtime(info)
    return float("inf") if when is None else now - when


def _drop_point_index(store: "Store", entry: "EntryInfo") -> None:
    """Remove a budget point's index marker (``<root>/points/<family[:2]>/<family>/<value>``, see
    :mod:`arlo_dag.engine.continuation`) with its entry."""
    point = entry.meta.get("continuation")
    if not isinstance(point, dict) or not isinstance(point.get("family"), str):
        return
    family = point["family"]
    store.backend.discard(store.aux_path("points", family[:2], family, str(point.get("value"))))


def evict(store: "Store", inv: Inventory, target: int, dry_run: bool = False,
          now: float | None = None) -> list["EntryInfo"]:
    """Remove entries of ``inv`` until the store holds at most ``target`` bytes (or nothing more may go).

    Args:
        store (Store): the store ``inv`` was taken from.
        inv (Inventory): a recent :func:`scan`.
        target (int): bytes.
        dry_run (bool, False): only say what would be removed.
        now (float, None): epoch seconds (tests); None: now.

    Returns:
        list[EntryInfo]: the entries removed (or that would be), in order.
    """
    now = time.time() if now is None else now
    grace = _grace(store)
    referrers: defaultdict[str, list[EntryInfo]] = defaultdict(list)
    for e in inv.entries:
        holder = (e.meta.get("refs") or {}).get("train_data")
        if isinstance(holder, str) and holder != e.key:
            referrers[holder].append(e)

    def last(e: "EntryInfo") -> float:
        return max([e.last_used, *(r.last_used for r in referrers[e.key])])

    def kept(e: "EntryInfo") -> bool:
        return inv.pins.pinned(e) or e.key in inv.leased

    order = sorted((e for e in inv.entries if not kept(e) and now - last(e) >= grace),
                   key=lambda e: (e.kind != "points", last(e)))
    total = inv.total
    gone: set[str] = set()
    removed: list[EntryInfo] = []
    for e in order:
        if total <= target:
            break
        group = [x for x in (e, *referrers[e.key]) if x.key not in gone]
        if e.key in gone or any(kept(x) or now - x.last_used < grace for x in group[1:]):
            continue  # a pinned, leased or fresh entry needs this one's dataset
        if not dry_run:
            if any(_marker_age(store, x.key, now) < grace or lease.is_held(store, x.key) for x in group):
                continue  # read or leased since the scan
            for x in group:
                store.delete(x.key)
                _drop_point_index(store, x)
        gone.update(x.key for x in group)
        total -= sum(x.size for x in group)
        removed.extend(group)
    if not dry_run and removed:
        led = _ledger(store)
        with led.lock:
            led.estimate = total
    return removed


def _fresh_wait(store: "Store", inv: Inventory, now: float) -> float | None:
    """Seconds until the first entry kept only by the grace period may go (None: there is none)."""
    grace = _grace(store)
    ages = [now - e.last_used for e in inv.entries
            if not inv.pins.pinned(e) and e.key not in inv.leased and now - e.last_used < grace]
    return None if not ages else grace - max(ages)


def enforce(store: "Store", final: bool = False, target: int | None = None) -> list["EntryInfo"]:
    """Evict down to :data:`LOW_WATER` of the cap (or to ``target`` bytes) when the store is over its cap.

    Args:
        store (Store): the store (nothing happens without a cap).
        final (bool, False): the end of a run: when what keeps the store over the cap is entries within
            their grace period, wait for them to age (at most the grace period) and evict again.
        target (int, None): evict down to this many bytes instead.

    Returns:
        list[EntryInfo]: the entries evicted.  Nothing happens while another process of this host
        evicts from the same local store.
    """
    cap = store.max_size
    if not cap:
        return []
    held = lease.acquire(store, EVICTION_LEASE)
    if held is None:
        return []
    removed: list[EntryInfo] = []
    try:
        deadline = time.monotonic() + _grace(store) + 1.0
        while True:
            inv = scan(store)
            if inv.total <= cap:
                break
            removed += evict(store, inv, int(cap * LOW_WATER) if target is None else target)
            if not final:
                break
            inv = scan(store)
            wait = _fresh_wait(store, inv, time.time()) if inv.total > cap else None
            if wait is None or time.monotonic() + wait > deadline:
                break
            time.sleep(max(wait, 0.0) + 0.05)
    finally:
        held.release()
    return removed


def make_room(store: "Store", n_bytes: int) -> bool:
    """Evict (as the cap would: unpinned, not leased, not fresh, least recently used first) until
    ``n_bytes`` more fit under what the store holds now; True when something was evicted.  Only with a
    cap set: a store without one is never evicted from."""
    if not store.max_size:
        return False
    inv = scan(store)
    margin = max(n_bytes // 10, 2**20)
    return bool(evict(store, inv, max(0, inv.total - n_bytes - margin)))


def after_run(store: "Store") -> list["EntryInfo"]:
    """At the end of a run that wrote: enforce the cap from a fresh look at the store (what the run's plan
    record and observed index added is not in the per-write estimate), at most every :data:`RUN_RESCAN_S`
    seconds per process (a tuning's trials each end a run; an object store's listing is not free)."""
    if not store.max_size:
        return []
    led = _ledger(store)
    with led.lock:
        due = led.estimate is None or led.estimate > store.max_size or time.monotonic() - led.scanned > RUN_RESCAN_S
    return enforce(store) if due else []


def after_write(store: "Store", n_bytes: int) -> list["EntryInfo"]:
    """Count a committed entry of ``n_bytes`` and enforce the cap when this process's estimate says so."""
    cap = store.max_size
    if not cap:
        return []
    led = _ledger(store)
    with led.lock:
        if led.estimate is not None:
            led.estimate += n_bytes
        due = (led.estimate is None or led.estimate > cap
               or (led.estimate > cap / 2 and time.monotonic() - led.scanned > RESCAN_S))
    return enforce(store) if due else []
