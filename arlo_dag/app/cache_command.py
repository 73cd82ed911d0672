"""``python -m arlo_dag cache {ls,size,show,gc,pin,unpin,rm,clear}``: inspect and prune the store.

- ``ls``: each entry's key, kind, stage, pipeline, size and last use (oldest use first; ``*``: pinned),
  then the bytes per kind;
- ``size``: the total, the bytes per kind (datasets, models, points, evaluations, the store's own
  records) and the size cap;
- ``show KEY``: one entry's manifest: its files (size, format, compression), metadata and the run-time
  inputs it was recorded with;
- ``gc --older-than 7d``: remove the entries not used (read or written) for that long; ``gc --max-size
  SIZE [--dry-run]``: evict as the size cap does (budget points first, least recently used first;
  never pinned, leased or just-used entries) until the store holds at most SIZE;
- ``pin NAME|KEY ...`` / ``unpin``: keep a pipeline's entries (or one entry) from eviction; ``pin``
  alone lists the pins;
- ``rm KEY [KEY ...]``: remove entries by key (a prefix of 8 or more digits, as ``ls`` shows them);
- ``clear``: remove everything, after asking (``--yes`` skips the question; without a terminal on
  stdin, ``--yes`` is required);
- ``init --shared PATH``: write a key file a team shares (PATH, or ``PATH/arlo_dag_cache.key`` for a
  folder; outside any store) and print how to point ``ARLO_DAG_CACHE_KEY_FILE`` at it.

``--trust-unsigned-store`` reads entries that are unsigned or signed with another key.

Only the store (and its plan records, for entries written before stages recorded their pipeline)
is read: no pipeline code is imported.
"""

from __future__ import annotations

import datetime
import sys
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import CacheError
from arlo_dag.engine import cache_admin, store_cap
from arlo_dag.engine.cache import EntryInfo, Store
from arlo_dag.engine.cache_admin import parse_duration, parse_size
from arlo_dag.engine.store_files import format_of

if TYPE_CHECKING:
    import argparse
    from collections.abc import Callable

__all__ = ["cache_command", "human_size"]


def human_size(n: float) -> str:
    """``1536`` -> ``'1.5 KiB'``."""
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _when(t):
    return datetime.datetime.fromtimestamp(t).strftime("%Y-%m-%d %H:%M")


def _table(head, rows, right=()):
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(head, widths)).rstrip()]
    for row in rows:
        lines.append("  ".join(str(c).rjust(w) if i in right else str(c).ljust(w)
                               for i, (c, w) in enumerate(zip(row, widths))).rstrip())
    return lines


def _by_kind(inv):
    """Lines: the bytes (and entries) of each kind."""
    rows = [(kind, "" if n is None else str(n), human_size(size)) for kind, (n, size) in inv.by_kind().items()]
    return _table(("kind", "entries", "size"), rows, right=(1, 2)) if rows else []


def _cap_line(store):
    cap = store.max_size
    return "size cap: none" if not cap else f"size cap: {human_size(cap)} ({cap} bytes)"


def _ls(store) -> int:
    inv = store_cap.scan(store)
    entries = sorted(inv.entries, key=lambda e: e.last_used)
    if entries:
        from_records = cache_admin.pipelines_from_records(store) if any(not e.pipeline for e in entries) else {}
        rows = [(e.key[:16] + ("*" if inv.pins.pinned(e) else "") + ("" if e.trusted else "!"), e.kind, e.stage,
                 e.pipeline or from_records.get(e.key, "-"), human_size(e.size), _when(e.last_used)) for e in entries]
        for line in _table(("key", "kind", "stage", "pipeline", "size", "last use"), rows, right=(4,)):
            print(line)
        print()
        for line in _by_kind(inv):
            print(line)
    pinned = " (*: pinned, never evicted)" if inv.pins and any(inv.pins.pinned(e) for e in entries) else ""
    if any(not e.trusted for e in entries):
        pinned += " (!: untrusted: not signed with your key, never read; evicted like the others)"
    print(f"{len(entries)} entries, {human_size(sum(e.size for e in entries))} in {store.root}{pinned}")
    return 0


def _size(store) -> int:
    inv = store_cap.scan(store)
    print(f"{human_size(inv.total)} in {len(inv.entries)} entries ({store.root})")
    for line in _by_kind(inv):
        print(f"  {line}")
    print(_cap_line(store))
    return 0


def _format_of(name, info) -> str:
    """What a stored file is: its format (as the manifest says, else from its name) and how it is compressed."""
    fmt = info.get("format") or format_of(name)
    fmt = "Parquet" if fmt == "parquet" else fmt
    if info.get("codec"):
        return f"{fmt}, {info['codec']} ({info['raw_size'] / max(info['size'], 1):.1f}x, {human_size(info['raw_size'])} raw)"
    if name.endswith(".zlib"):
        return f"{fmt}, zlib"
    if name.endswith(".parquet"):
        return f"{fmt} (its own codec)"
    return f"{fmt}, uncompressed"


def _describe_observed(item):
    if not isinstance(item, dict):
        return repr(item)
    describe_input: Callable[..., Any] | None
    try:
        from arlo_dag.identity.observed import describe_input
    except ImportError:
        describe_input = None
    if describe_input is not None:
        try:
            return describe_input(item)
        except (KeyError, TypeError, ValueError):
            pass
    kind = item.get("kind", "input")
    rest = ", ".join(f"{k}={v}" for k, v in item.items() if k != "kind")
    return f"{kind}: {rest}"


def _show(store, prefix) -> int:
    key = store.resolve_key(prefix)
    manifest = store.manifest(key)
    if manifest is None:
        raise CacheError(f"Cache entry {key} in {store.root!r} has no trusted manifest (damaged, or not signed with "
                         "your key; --trust-unsigned-store shows it anyway).")
    meta = dict(manifest.get("meta") or {})
    try:
        used = cache_admin.mtime(store.fs.info(store._used_marker(key)))
    except (FileNotFoundError, OSError):
        used = None
    entry = EntryInfo.of(key, manifest, last_used=used)
    print(f"key       {key}")
    print(f"kind      {entry.kind}" + ("  (pinned)" if cache_admin.pins(store).pinned(entry) else ""))
    print(f"stage     {meta.pop('stage', '?')}")
    print(f"pipeline  {meta.pop('pipeline', '') or '-'}")
    seconds = meta.pop("seconds", None)
    if isinstance(seconds, (int, float)):
        print(f"seconds   {seconds:.3f} (to compute)")
    print(f"created   {_when(manifest.get('created', 0.0))}")
    print(f"last use  {_when(entry.last_used) if used else 'never read'}")
    from arlo_dag.engine.store_signing import why_untrusted

    why = why_untrusted(manifest, key, store._secret)
    print("signed    " + ("yes (HMAC-SHA256 with your key, verified)" if why is None else
                          f"no: {why} (shown because of --trust-unsigned-store)"))
    print("files")
    rows = [(name, human_size(i["size"]), _format_of(name, i), i["sha256"][:16])
            for name, i in sorted(manifest["files"].items())]
    for line in _table(("  name", "size", "format", "sha256"), [("  " + r[0], *r[1:]) for r in rows], right=(1,)):
        print(line)
    observed = meta.pop("observed", None)
    for name, value in sorted(meta.items()):
        if name == "refs" and not value:
            continue
        if name == "refs" and isinstance(value, dict):
            value = ", ".join(f"{k} -> {str(v)[:16]}" for k, v in value.items())
        if name == "continuation" and isinstance(value, dict):
            value = f"budget point {value.get('budget')}={value.get('value')} of family {str(value.get('family'))[:16]}"
        print(f"{name:9} {value}")
    if observed is not None:
        if isinstance(observed, list) and observed:
            print(f"observed  {len(observed)} run-time input{'s' if len(observed) != 1 else ''}")
            for item in observed:
                print(f"  - {_describe_observed(item)}")
        else:
            print(f"observed  {observed if observed else 'none'}")
    return 0


def _gc(store, args) -> int:
    if args.older_than is None and args.max_size is None:
        raise CacheError("cache gc: give --older-than AGE, --max-size SIZE, or both.")
    removed = []
    if args.older_than is not None:
        old = store.gc(parse_duration(args.older_than), dry_run=args.dry_run)
        removed += old
        print(f"{'would remove' if args.dry_run else 'removed'} {len(old)} entries "
              f"({human_size(sum(e.size for e in old))}) unused for {args.older_than} from {store.root}")
    if args.max_size is not None:
        target = parse_size(args.max_size, "--max-size") or 0
        inv = store_cap.scan(store)
        if args.dry_run and removed:
            gone = {e.key for e in removed}
            inv.entries = [e for e in inv.entries if e.key not in gone]
        before = inv.total
        evicted = store_cap.evict(store, inv, target, dry_run=args.dry_run) if target else []
        after = before - sum(e.size for e in evicted)
        for e in evicted:
            print(f"  {'would evict' if args.dry_run else 'evicted'} {e.key[:16]}  {e.kind:11} {e.stage}  "
                  f"{human_size(e.size)}, last use {_when(e.last_used)}")
        print(f"{'would evict' if args.dry_run else 'evicted'} {len(evicted)} entries "
              f"({human_size(before - after)}): {human_size(after)} left, for a --max-size of "
              f"{human_size(target)} ({store.root})")
        if after > target:
            print(f"the rest is pinned, being computed, or used in the last {store_cap._grace(store):.0f} s")
    return 0


def _pin(store, args) -> int:
    if args.unpin:
        for name in args.names:
            kind, target = cache_admin.unpin(store, name)
            print(f"unpinned {'pipeline' if kind == 'pipelines' else 'entry'} {target}")
        return 0
    if not args.names:
        current = cache_admin.pins(store)
        for name in sorted(current.pipelines):
            print(f"pipeline  {name}")
        for key in sorted(current.keys):
            print(f"entry     {key}")
        if not current:
            print(f"nothing is pinned in {store.root}")
        return 0
    for name in args.names:
        kind, target = cache_admin.pin(store, name)
        print(f"pinned {'pipeline' if kind == 'pipelines' else 'entry'} {target}: never evicted by the size cap")
    return 0


def _confirm(store, n, yes) -> bool:
    if yes:
        return True
    if not sys.stdin.isatty():
        raise CacheError(f"cache clear would remove {n} entries from {store.root!r}: pass --yes (stdin is not a "
                         "terminal, so it cannot ask).")
    answer = input(f"Remove all {n} entries from {store.root!r}? [y/N] ")
    return answer.strip().lower() in ("y", "yes")


def _init(args) -> int:
    """``cache init --shared PATH``: create (or keep) a shared key file and say how to use it."""
    import os

    from arlo_dag.engine.store_signing import KEY_FILE_ENV, create_key_file

    if not args.shared:
        raise CacheError("cache init: give --shared PATH (a key file, or a folder to put one in).")
    path = os.path.abspath(os.path.expanduser(args.shared))
    if os.path.isdir(path) or args.shared.endswith(os.sep):
        path = os.path.join(path, "arlo_dag_cache.key")
    store_dir = args.cache_dir if "://" not in args.cache_dir else None
    if store_dir is not None and os.path.commonpath([path, os.path.abspath(store_dir)]) == os.path.abspath(store_dir):
        raise CacheError(f"cache init: the key file {path!r} would be inside the store {store_dir!r}: whoever can "
                         "write the store could read or replace it. Put it outside any store.")
    created = create_key_file(path, shared=True)
    print(f"{'created' if created else 'kept the existing'} shared cache key file {path} (mode "
          f"{os.stat(path).st_mode & 0o777:o}: readable by its group; chgrp it to your team's group)")
    print(f"everyone who shares the store sets, for every run and Dask worker:\n  export {KEY_FILE_ENV}={path}")
    print("entries written before with another key are refused once and recomputed")
    return 0


def cache_command(args: argparse.Namespace) -> int:
    """Run the parsed ``cache`` arguments.

    Raises:
        CacheError: a bad duration or size, a key that matches no entry (or several), ``clear`` without
            ``--yes`` and no terminal.
    """
    action = args.action
    if action == "init":
        return _init(args)
    store = Store(args.cache_dir, trust_unsigned=getattr(args, "trust_unsigned_store", False) or None)
    if action == "ls":
        return _ls(store)
    if action == "size":
        return _size(store)
    if action == "show":
        return _show(store, args.key)
    if action == "gc":
        return _gc(store, args)
    if action in ("pin", "unpin"):
        args.unpin = action == "unpin"
        return _pin(store, args)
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
