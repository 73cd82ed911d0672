"""``python -m arlo_dag export STAGE_OR_KEY OUT``: write a cached dataset to Parquet or HDF5.

The entry is found by its cache key (or a unique prefix of it, as ``cache ls`` shows), or by a stage
name (a block's ``obj_name`` such as ``random_data``, or a node name such as ``0:random_data``) in
the plan records the store keeps of each pipeline's last run (``<store>/plans/``): ``--pipeline``
picks the record, else the most recent record naming that stage.  The dataset the stage's output
carries is written as ``.parquet`` (:func:`~arlo_dag.units.dataset.write_parquet`, lossless) or
``.h5``/``.hdf5`` (D4RL's flat keys: :func:`~arlo_dag.units.dataset_io.write_hdf5`).
"""

from __future__ import annotations

import json
import re
from typing import TYPE_CHECKING

from arlo_dag.core.errors import CacheError, DataSetError
from arlo_dag.engine.cache import Store

if TYPE_CHECKING:
    import argparse

__all__ = ["export_command", "find_entry"]

_HEX = re.compile(r"^[0-9a-f]{6,}$")
_FORMATS = {".parquet": "parquet", ".h5": "hdf5", ".hdf5": "hdf5"}


def _records(store):
    """The plan records, newest first: ``[(plan name, record)]``."""
    try:
        paths = store.fs.glob(store.aux_path("plans", "*.json"))
    except (FileNotFoundError, OSError):
        return []
    dated = []
    for path in paths:
        try:
            mtime = store.fs.info(path).get("mtime", 0) or 0
            with store.fs.open(path, "r") as fh:
                record = json.load(fh)
        except (OSError, ValueError):
            continue
        when = mtime.timestamp() if hasattr(mtime, "timestamp") else float(mtime)
        dated.append((when, record.get("plan", ""), record))
    return [(name, record) for _, name, record in sorted(dated, key=lambda t: -t[0])]


def find_entry(store: Store, target: str, pipeline: str | None = None) -> str:
    """The key of the entry ``target`` names (a key, a key prefix, or a stage of a recorded run).

    Raises:
        CacheError: nothing matches (the message lists the recorded stages), or ``--pipeline`` names
            no record.
    """
    if _HEX.match(target):
        try:
            return store.resolve_key(target)
        except CacheError:
            pass  # maybe a stage named like hex digits
    records = _records(store)
    if pipeline is not None:
        records = [(n, r) for n, r in records if n == pipeline]
        if not records:
            raise CacheError(f"export: the store {store.root!r} has no record of a run of the pipeline {pipeline!r}.")
    stages = []
    for name, record in records:
        for node_name, node in (record.get("nodes") or {}).items():
            stages.append(f"{name}:{node_name}")
            if target in (node_name, node_name.split(":", 1)[-1]) and node.get("key"):
                return node["key"]
    raise CacheError(f"export: {target!r} is neither a cache key nor a stage of a recorded run in {store.root!r} "
                     f"(recorded: {stages[:20]}).")


def export_command(args: argparse.Namespace) -> int:
    """Write the dataset of ``args.target``'s entry to ``args.out``.

    Raises:
        CacheError: no such entry, or the entry is missing or unreadable.
        DataSetError: an unknown output format, or an entry that holds no TabularDataSet.
    """
    from arlo_dag.engine.outputs_io import load_output
    from arlo_dag.units.dataset import TabularDataSet, write_parquet

    suffix = "." + args.out.rsplit(".", 1)[-1].lower() if "." in args.out else ""
    if suffix not in _FORMATS:
        raise DataSetError(f"export: {args.out!r}: the file must end in .parquet, .h5 or .hdf5.")
    store = Store(args.cache_dir, trust_unsigned=getattr(args, "trust_unsigned_store", False) or None)
    key = find_entry(store, args.target, args.pipeline)
    loaded = load_output(store, key)
    if loaded is None:
        raise CacheError(f"export: the entry {key[:16]} is missing or damaged in {store.root!r} (run the pipeline "
                         "again to recompute it).")
    data = loaded[0].train_data
    if not isinstance(data, TabularDataSet) or len(data) == 0:
        raise DataSetError(f"export: the entry {key[:16]} holds no dataset (its stage's output carries "
                           f"{type(data).__name__}).")
    if _FORMATS[suffix] == "parquet":
        write_parquet(data, args.out)
    else:
        from arlo_dag.units.dataset_io import write_hdf5

        write_hdf5(data, args.out)
    print(f"exported {len(data)} transitions of entry {key[:16]} ({data.obj_name}) to {args.out}")
    return 0
