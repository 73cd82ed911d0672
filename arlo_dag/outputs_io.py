"""How a :class:`BlockOutput` becomes the files of a store entry, and back.

The dataset goes to ``train_data.parquet``; everything else (env spec, policy, evaluation, extras)
to ``artefacts.pkl`` with cloudpickle.  A dataset passed through unchanged from upstream is not
written again: the entry records the key of the entry that holds it (``refs.train_data``).
"""

import io

import cloudpickle

from .block import BlockOutput
from .dataset import TabularDataSet, read_parquet, write_parquet
from .errors import CacheError

__all__ = ["save_output", "load_output"]


def save_output(store, key, output, meta, data_holder=None):
    """Write ``output`` under ``key``.

    Args:
        data_holder (str, None): key of an entry already holding ``output.train_data``
            (the dataset was passed through); then the dataset is referenced, not copied.

    Returns:
        str or None: the key of the entry that holds this output's dataset.
    """
    files, refs = {}, {}
    data = output.train_data
    holder = None
    if data is not None:
        if data_holder is not None:
            refs["train_data"] = holder = data_holder
        elif isinstance(data, TabularDataSet):
            buf = io.BytesIO()
            write_parquet(data, buf)
            files["train_data.parquet"] = buf.getvalue()
            holder = key
    rest = output.replace(train_data=None)
    if data is not None and not isinstance(data, TabularDataSet):
        rest.extras = {**rest.extras, "__train_data__": data}
    files["artefacts.pkl"] = cloudpickle.dumps(rest)
    store.put(key, files, meta={**meta, "refs": refs})
    return holder


def load_output(store, key, known_data=None):
    """Read the output under ``key``: ``(BlockOutput, data_holder_key)`` or None when absent/invalid.

    Args:
        known_data (tuple, None): ``(holder_key, dataset)`` already in memory (the upstream's), used
            instead of reading that holder's Parquet again.
    """
    got = store.get(key)
    if got is None:
        return None
    files, manifest = got
    try:
        output = cloudpickle.loads(files["artefacts.pkl"])
    except Exception:  # an entry from an incompatible version: treat as missing
        store.delete(key)
        return None
    if not isinstance(output, BlockOutput):
        raise CacheError(f"Cache entry {key[:12]} does not hold a BlockOutput.")
    refs = manifest.get("meta", {}).get("refs", {})
    holder = None
    if "train_data.parquet" in files:
        output.train_data = read_parquet(io.BytesIO(files["train_data.parquet"]))
        holder = key
    elif "train_data" in refs and known_data is not None and refs["train_data"] == known_data[0]:
        holder, output.train_data = known_data
    elif "train_data" in refs:
        holder = refs["train_data"]
        held = store.get(holder)
        if held is None or "train_data.parquet" not in held[0]:
            store.delete(key)  # its dataset is gone: recompute
            return None
        output.train_data = read_parquet(io.BytesIO(held[0]["train_data.parquet"]))
    elif "__train_data__" in output.extras:
        output.train_data = output.extras.pop("__train_data__")
    return output, holder
