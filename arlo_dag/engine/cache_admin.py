"""Housekeeping of a :class:`~arlo_dag.engine.cache.Store`: last uses, key prefixes, garbage collection,
sizes and durations, the kind of an entry, and pins.

Used by ``python -m arlo_dag cache ...`` and by the size cap (:mod:`arlo_dag.engine.store_cap`); each
function takes the store.

**Kinds.** An entry's kind is read from its manifest (no pipeline code is imported): ``points`` (a
budget point: its metadata has a ``continuation`` section), ``datasets`` (the stage's block class is a
DataGeneration, DataPreparation or FeatureEngineering block by ARLO's names, automatic ones included,
or another stage's entry that holds a Parquet file), ``models`` (a ModelGeneration block,
``AutoModelGeneration``, ``AutoRLPipeline``: with the dataset it learnt on when it holds that too),
``evaluations`` (a metric's result, what a tuning's trials score: ``DiscountedReward``,
``TDError``...), else ``other``; a ``kind`` in the metadata wins.  Beside the entries the store holds its own records: ``plan records`` (``plans/``, what
``--explain`` compares with) and the ``observed index`` (``observed/``, the run-time inputs of stages).

**Pins.** ``pins/pipelines/<name>`` and ``pins/keys/<key>`` (empty markers) keep a pipeline's entries
(its budget points too), or one entry, from eviction by the size cap; ``cache gc --older-than`` and
``cache rm`` still remove them.
"""

import re
import time
import urllib.parse
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import CacheError

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.store_files import EntryInfo

__all__ = ["last_uses", "resolve_key", "gc", "parse_duration", "parse_size", "entry_kind", "KINDS", "AUX_KINDS",
           "aux_sizes", "Pins", "pins", "pin", "unpin", "pipelines_from_records"]

_MANIFEST = "manifest.json"
_UNITS = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}
KINDS = ("datasets", "models", "points", "evaluations", "other")
AUX_KINDS = {"plan records": "plans", "observed index": "observed"}  # kind -> folder under the root
_DATASET_CLASSES = ("DataGeneration", "DataPreparation", "FeatureEngineering")
_MODEL_CLASSES = ("ModelGeneration", "AutoRL")
_METRIC_SUFFIXES = ("Reward", "Error", "Metric", "Return")
_SIZE = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*([kmgt]?)(i?)b?\s*$", re.IGNORECASE)
_POWERS = {"": 0, "k": 1, "m": 2, "g": 3, "t": 4}


def parse_duration(text: str | float) -> float:
    """Seconds in a duration such as ``'90s'``, ``'30m'``, ``'12h'``, ``'7d'``, ``'2w'`` (a bare number: seconds).

    Raises:
        CacheError: naming the text, when it is not such a duration.
    """
    raw = str(text).strip().lower()
    unit = raw[-1:] if raw[-1:] in _UNITS else "s"
    number = raw[:-1] if raw[-1:] in _UNITS else raw
    try:
        value = float(number)
    except ValueError:
        value = -1.0
    if not value >= 0:
        raise CacheError(f"--older-than: {text!r} is not a duration such as 90s, 30m, 12h, 7d or 2w.")
    return value * _UNITS[unit]


def parse_size(text: str | float, what: str = "size") -> int | None:
    """Bytes in a size as ccache writes them: ``'5G'``/``'5GB'`` (10^9), ``'5Gi'``/``'5GiB'`` (2^30), ``k``, ``M``,
    ``T`` likewise, a bare number in bytes; ``0``, ``'none'``, ``'off'`` or ``'unlimited'``: no limit (None).

    Raises:
        CacheError: naming ``what`` and the text, when it is not such a size.
    """
    if isinstance(text, bool):
        raise CacheError(f"{what}: {text!r} is not a size such as 500M, 5G or 5GiB.")
    if isinstance(text, (int, float)):
        if text < 0:
            raise CacheError(f"{what}: {text!r} is not a size (bytes >= 0).")
        return int(text) or None
    raw = str(text).strip()
    if raw.lower() in ("none", "off", "unlimited", "0"):
        return None
    match = _SIZE.match(raw)
    if match is None:
        raise CacheError(f"{what}: {text!r} is not a size such as 500M, 5G or 5GiB (0 or 'none': no limit).")
    number, prefix, binary = match.groups()
    base = 1024 if binary else 1000
    return int(float(number) * base ** _POWERS[prefix.lower()]) or None


def last_uses(store: "Store") -> dict[str, float]:
    """``{key: epoch seconds}`` of every recorded use in ``store`` (its ``used/`` markers)."""
    out: dict[str, float] = {}
    try:
        store.fs.invalidate_cache()
        listing = store.fs.find(f"{store.base}/used", detail=True)
    except (FileNotFoundError, OSError):
        return out
    for path, info in listing.items():
        when = mtime(info)
        if when is not None:
            out[path.rstrip("/").rsplit("/", 1)[-1]] = when
    return out


def mtime(info: Mapping[str, Any]) -> float | None:
    """The modification time (epoch seconds) in an fsspec ``info`` record, whatever the backend calls it;
    None when it has none."""
    when = info.get("mtime", info.get("LastModified", info.get("created")))
    if hasattr(when, "timestamp"):
        when = when.timestamp()
    return float(when) if isinstance(when, (int, float)) else None




def aux_sizes(store: "Store") -> dict[str, int]:
    """``{'plan records': bytes, 'observed index': bytes}``: the store's own records beside the entries."""
    out = {}
    for kind, folder in AUX_KINDS.items():
        try:
            listing = store.fs.find(store.aux_path(folder), detail=True)
        except (FileNotFoundError, OSError):
            listing = {}
        out[kind] = sum(int(info.get("size") or 0) for info in listing.values())
    return out


def entry_kind(manifest: Mapping[str, Any]) -> str:
    """The kind of the entry of ``manifest``: one of :data:`KINDS` (see the module docstring)."""
    meta = manifest.get("meta") or {}
    if isinstance(meta.get("kind"), str) and meta["kind"]:
        return str(meta["kind"])
    if "continuation" in meta:
        return "points"
    cls = str(meta.get("stage", "")).split("(", 1)[0].strip()
    if any(name in cls for name in _DATASET_CLASSES):  # AutoFeatureEngineering too
        return "datasets"
    if any(name in cls for name in _MODEL_CLASSES):  # a model that holds the dataset it learnt on too
        return "models"
    if any(name.endswith(".parquet") for name in manifest.get("files") or {}):
        return "datasets"
    if cls.endswith(_METRIC_SUFFIXES):
        return "evaluations"
    return "other"


def resolve_key(store: "Store", prefix: str) -> str:
    """The full key of the one entry whose key starts with ``prefix`` (as ``cache ls`` shows 16 digits).

    Raises:
        CacheError: no entry, or several entries, start with ``prefix``.
    """
    if not isinstance(prefix, str) or not prefix:
        raise CacheError(f"A cache key must be a non-empty str, got {prefix!r}.")
    try:
        store.fs.invalidate_cache()
        found = store.fs.glob(f"{store.base}/entries/{prefix[:2]}*/{prefix}*/{_MANIFEST}")
    except (FileNotFoundError, OSError):
        found = []
    keys: list[str] = sorted({p.rstrip("/").split("/")[-2] for p in found})
    if not keys:
        raise CacheError(f"No cache entry in {store.root!r} has a key starting with {prefix!r}.")
    if len(keys) > 1:
        raise CacheError(f"{len(keys)} cache entries in {store.root!r} have a key starting with {prefix!r}: "
                         f"give more digits ({', '.join(k[:16] for k in keys[:5])}...).")
    return keys[0]


def gc(store: "Store", older_than: float, now: float | None = None, dry_run: bool = False) -> list["EntryInfo"]:
    """Remove the entries not used (read or written) for ``older_than`` seconds, and leftovers of
    interrupted writes as old.

    Args:
        store (Store): the store.
        older_than (float): seconds; must be >= 0.
        now (float, None): the current epoch time (tests); None: ``time.time()``.
        dry_run (bool, False): only say which entries would be removed.

    Returns:
        list[EntryInfo]: the entries removed (or that would be).

    Raises:
        CacheError: a negative or non-numeric ``older_than``.
    """
    if isinstance(older_than, bool) or not isinstance(older_than, (int, float)) or older_than < 0:
        raise CacheError(f"Store.gc: 'older_than' must be a number of seconds >= 0, got {older_than!r}.")
    limit = (time.time() if now is None else now) - older_than
    removed = [e for e in store.entries() if e.last_used < limit]
    if dry_run:
        return removed
    for e in removed:
        store.delete(e.key)
    store.backend.sweep_tmp(limit)
    return removed


def pipelines_from_records(store: "Store") -> dict[str, str]:
    """``{key: pipeline}`` from the plan records under ``<store>/plans/`` (older entries lack the name)."""
    import json

    out: dict[str, str] = {}
    try:
        paths = store.fs.glob(store.aux_path("plans", "*.json"))
    except (FileNotFoundError, OSError):
        return out
    for path in paths:
        try:
            with store.fs.open(path, "r") as fh:
                record = json.load(fh)
        except (OSError, ValueError):
            continue
        for node in (record.get("nodes") or {}).values():
            if isinstance(node, dict) and node.get("key"):
                out.setdefault(node["key"], record.get("plan", ""))
    return out


# -- pins ------------------------------------------------------------------------------------------------------
class Pins:
    """The pinned pipelines and keys of a store; ``pinned(entry)`` says whether an entry is kept."""

    __slots__ = ("pipelines", "keys", "_from_records", "_store")

    def __init__(self, pipelines: Iterable[str] = (), keys: Iterable[str] = (), store: "Store | None" = None) -> None:
        self.pipelines, self.keys = set(pipelines), set(keys)
        self._from_records: dict[str, str] | None = None
        self._store = store

    def __bool__(self) -> bool:
        return bool(self.pipelines or self.keys)

    def pinned(self, entry: "EntryInfo") -> bool:
        """True when ``entry``'s key, or the pipeline that wrote it (from the plan records for an older
        entry), is pinned."""
        if entry.key in self.keys:
            return True
        if not self.pipelines:
            return False
        pipeline = entry.pipeline
        if not pipeline and self._store is not None:  # an older entry: its pipeline from the plan records
            if self._from_records is None:
                self._from_records = pipelines_from_records(self._store)
            pipeline = self._from_records.get(entry.key, "")
        return pipeline in self.pipelines


def _pin_path(store: "Store", kind: str, name: str) -> str:
    return store.aux_path("pins", kind, urllib.parse.quote(name, safe=""))


def pins(store: "Store") -> Pins:
    """The store's :class:`Pins` (none when it has no ``pins/`` folder)."""
    found: dict[str, set[str]] = {"pipelines": set(), "keys": set()}
    try:
        store.fs.invalidate_cache()
        paths = store.fs.find(store.aux_path("pins"))
    except (FileNotFoundError, OSError):
        paths = []
    for path in paths:
        kind, name = path.rstrip("/").split("/")[-2:]
        if kind in found:
            found[kind].add(urllib.parse.unquote(name))
    return Pins(found["pipelines"], found["keys"], store=store)


def _target(store: "Store", name: str) -> tuple[str, str]:
    """``('pipelines', name)`` when some entry or plan record names that pipeline, else ``('keys', key)``
    for a key prefix that names one entry."""
    known = {e.pipeline for e in store.entries()} | set(pipelines_from_records(store).values())
    if name in known - {""}:
        return "pipelines", name
    try:
        return "keys", store.resolve_key(name)
    except CacheError:
        names = ", ".join(sorted(known - {""})[:8]) or "none"
        raise CacheError(f"{name!r} is neither a pipeline with entries in {store.root!r} (those: {names}) nor "
                         "the key (or unique prefix) of an entry.") from None


def pin(store: "Store", name: str) -> tuple[str, str]:
    """Pin the pipeline ``name`` (every entry it wrote and writes) or the entry whose key starts with ``name``.

    Returns:
        tuple: ``('pipelines', name)`` or ``('keys', full key)``.

    Raises:
        CacheError: ``name`` is neither; the marker cannot be written.
    """
    kind, target = _target(store, name)
    path = _pin_path(store, kind, target)
    try:
        store.fs.makedirs(path.rsplit("/", 1)[0], exist_ok=True)
        store.fs.pipe_file(path, b"")
    except OSError as exc:
        raise CacheError(f"Could not pin {target!r} in {store.root!r}: {exc}") from exc
    return kind, target


def unpin(store: "Store", name: str) -> tuple[str, str]:
    """Remove the pin of the pipeline or key ``name`` (a key prefix too); returns what was unpinned.

    Raises:
        CacheError: nothing of that name is pinned.
    """
    current = pins(store)
    if name in current.pipelines:
        kind, target = "pipelines", name
    else:
        keys = [k for k in current.keys if k.startswith(name)]
        if len(keys) != 1:
            raise CacheError(f"{name!r} is not pinned in {store.root!r} (pinned: pipelines "
                             f"{sorted(current.pipelines)}, keys {sorted(k[:16] for k in current.keys)}).")
        kind, target = "keys", keys[0]
    try:
        store.fs.rm(_pin_path(store, kind, target))
    except (FileNotFoundError, OSError):
        pass
    return kind, target
