"""Housekeeping of a :class:`~arlo_dag.engine.cache.Store`: last uses, key prefixes, garbage collection.

Used by ``python -m arlo_dag cache ls|rm|gc``; each function takes the store.
"""

import os
import shutil
import time

from arlo_dag.core.errors import CacheError

__all__ = ["last_uses", "resolve_key", "gc", "parse_duration"]

_MANIFEST = "manifest.json"
_UNITS = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}


def parse_duration(text):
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


def last_uses(store):
    """``{key: epoch seconds}`` of every recorded use."""
    out = {}
    try:
        store.fs.invalidate_cache()
        listing = store.fs.find(f"{store._base}/used", detail=True)
    except (FileNotFoundError, OSError):
        return out
    for path, info in listing.items():
        when = info.get("mtime", info.get("LastModified", info.get("created")))
        if hasattr(when, "timestamp"):
            when = when.timestamp()
        if isinstance(when, (int, float)):
            out[path.rstrip("/").rsplit("/", 1)[-1]] = float(when)
    return out


def resolve_key(store, prefix):
    """The full key of the one entry whose key starts with ``prefix`` (as ``cache ls`` shows 16 digits).

    Raises:
        CacheError: no entry, or several entries, start with ``prefix``.
    """
    if not isinstance(prefix, str) or not prefix:
        raise CacheError(f"A cache key must be a non-empty str, got {prefix!r}.")
    try:
        store.fs.invalidate_cache()
        found = store.fs.glob(f"{store._base}/entries/{prefix[:2]}*/{prefix}*/{_MANIFEST}")
    except (FileNotFoundError, OSError):
        found = []
    keys = sorted({p.rstrip("/").split("/")[-2] for p in found})
    if not keys:
        raise CacheError(f"No cache entry in {store.root!r} has a key starting with {prefix!r}.")
    if len(keys) > 1:
        raise CacheError(f"{len(keys)} cache entries in {store.root!r} have a key starting with {prefix!r}: "
                         f"give more digits ({', '.join(k[:16] for k in keys[:5])}...).")
    return keys[0]


def gc(store, older_than, now=None):
    """Remove the entries not used (read or written) for ``older_than`` seconds, and leftovers of
    interrupted writes as old.

    Args:
        older_than (float): seconds; must be >= 0.
        now (float, None): the current epoch time (tests); None: ``time.time()``.

    Returns:
        list[EntryInfo]: the entries removed.

    Raises:
        CacheError: a negative or non-numeric ``older_than``.
    """
    if isinstance(older_than, bool) or not isinstance(older_than, (int, float)) or older_than < 0:
        raise CacheError(f"Store.gc: 'older_than' must be a number of seconds >= 0, got {older_than!r}.")
    limit = (time.time() if now is None else now) - older_than
    removed = [e for e in store.entries() if e.last_used < limit]
    for e in removed:
        store.delete(e.key)
    if store._local:
        tmp = f"{store._base}/tmp"
        for name in os.listdir(tmp) if os.path.isdir(tmp) else []:
            path = os.path.join(tmp, name)
            try:
                if os.path.getmtime(path) < limit:
                    shutil.rmtree(path) if os.path.isdir(path) else os.remove(path)
            except OSError:
                pass
    return removed

