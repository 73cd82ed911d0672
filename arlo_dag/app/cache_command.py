"""``python -m arlo_dag cache {ls,size,gc,rm,clear}``: inspect and prune the store.

- ``ls``: each entry's key, stage, pipeline, size and last use (oldest use first);
- ``size``: the total;
- ``gc --older-than 7d``: remove the entries not used (read or written) for that long;
- ``rm KEY [KEY ...]``: remove entries by key (a prefix of 8 or more digits, as ``ls`` shows them);
- ``clear``: remove everything, after asking (``--yes`` skips the question; without a terminal on
  stdin, ``--yes`` is required).

Only the store (and its plan records, for entries written before stages recorded their pipeline)
is read: no pipeline code is imported.
"""

import datetime
import json
import sys

from arlo_dag.core.errors import CacheError
from arlo_dag.engine.cache import Store
from arlo_dag.engine.cache_admin import parse_duration

__all__ = ["cache_command", "human_size"]


def human_size(n):
    """``1536`` -> ``'1.5 KiB'``."""
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _when(t):
    return datetime.datetime.fromtimestamp(t).strftime("%Y-%m-%d %H:%M")


def _pipelines_from_records(store):
    """``{key: pipeline}`` from the plan records under ``<store>/plans/`` (older entries lack the name)."""
    out = {}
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


def _ls(store):
    entries = sorted(store.entries(), key=lambda e: e.last_used)
    if entries:
        from_records = _pipelines_from_records(store) if any(not e.pipeline for e in entries) else {}
        rows = [(e.key[:16], e.stage, e.pipeline or from_records.get(e.key, "-"), human_size(e.size),
                 _when(e.last_used)) for e in entries]
        head = ("key", "stage", "pipeline", "size", "last use")
        widths = [max(len(x) for x in col) for col in zip(head, *rows)]
        print("  ".join(h.ljust(w) for h, w in zip(head, widths)).rstrip())
        for row in rows:
            print("  ".join(c.rjust(w) if i == 3 else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths))).rstrip())
    print(f"{len(entries)} entries, {human_size(sum(e.size for e in entries))} in {store.root}")
    return 0


def _confirm(store, n, yes):
    if yes:
        return True
    if not sys.stdin.isatty():
        raise CacheError(f"cache clear would remove {n} entries from {store.root!r}: pass --yes (stdin is not a "
                         "terminal, so it cannot ask).")
    answer = input(f"Remove all {n} entries from {store.root!r}? [y/N] ")
    return answer.strip().lower() in ("y", "yes")


def cache_command(args):
    """Run the parsed ``cache`` arguments.

    Raises:
        CacheError: a bad duration, a key that matches no entry (or several), ``clear`` without ``--yes``
            and no terminal.
    """
    store = Store(args.cache_dir)
    action = args.action
    if action == "ls":
        return _ls(store)
    if action == "size":
        entries = store.entries()
        print(f"{human_size(sum(e.size for e in entries))} in {len(entries)} entries ({store.root})")
        return 0
    if action == "gc":
        removed = store.gc(parse_duration(args.older_than))
        print(f"removed {len(removed)} entries ({human_size(sum(e.size for e in removed))}) unused for "
              f"{args.older_than} from {store.root}")
        return 0
    if action == "rm":
        keys = [store.resolve_key(k) for k in args.keys]  # all resolved before any is removed
        for key in keys:
            store.delete(key)
            print(f"removed {key}")
        return 0
    n = len(store.entries())
    if not _confirm(store, n, args.yes):
        print("nothing removed")
        return 1
    store.clear()
    print(f"cleared {n} entries from {store.root}")
    return 0
