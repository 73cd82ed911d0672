"""How a :class:`BlockOutput` becomes the files of a store entry, and back.

The dataset goes to ``train_data.parquet``; everything else (env spec, policy, evaluation, extras)
under the base name ``artefacts`` in the formats of :mod:`arlo_dag.engine.safe_formats`: arrays in
``artefacts.npz``, scikit-learn estimators (FQI's forests) as ``.skops``, XGBoost and CatBoost models in
their own model files, torch weights in ``artefacts.safetensors``, and the rest (the policy wrapper, the
env spec) in a small cloudpickle skeleton ``artefacts.pkl`` that refers to them (the store compresses
large files: :mod:`arlo_dag.engine.store_codec`).  Entries of older versions (one whole pickle
``artefacts.pkl``, or ``artefacts.pkl.zlib``, the same bytes zlib-compressed) still read.  A dataset passed through unchanged from upstream is
not written again: the entry records the key of the entry that holds it (``refs.train_data``).
"""

import io
import warnings
import zlib
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import cloudpickle

from arlo_dag.core.errors import CacheEntryUnreadableError, CacheError
from arlo_dag.engine import safe_formats
from arlo_dag.engine.output import BlockOutput
from arlo_dag.engine.store_signing import UntrustedEntryWarning
from arlo_dag.units.dataset import TabularDataSet, read_parquet, write_parquet

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store

__all__ = ["save_output", "load_output", "serialise_output", "ARTEFACTS", "ARTEFACTS_ZLIB"]

ARTEFACTS = "artefacts.pkl"  # the pickle skeleton (or an older entry's whole pickle)
_BASE = "artefacts"
ARTEFACTS_ZLIB = "artefacts.pkl.zlib"  # the same pickle, zlib-compressed: what older versions wrote, still read


def serialise_output(output: BlockOutput, key: str,
                     data_holder: str | None = None) -> tuple[dict[str, bytes], dict[str, str], str | None]:
    """The files of ``output``'s entry: ``(files, refs, holder)``.

    Args:
        output (BlockOutput): the stage's output.
        key (str): the entry's key (the holder of its own dataset).
        data_holder (str, None): key of an entry already holding ``output.train_data`` (the dataset was
            passed through); then the dataset is referenced (``refs['train_data']``), not copied.

    Returns:
        tuple: ``(files: {name: bytes}, refs: dict, holder: key of the entry holding the dataset, or None)``.
    """
    files: dict[str, bytes] = {}
    refs: dict[str, str] = {}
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
    files.update(safe_formats.encode(rest, _BASE))
    return files, refs, holder


def save_output(store: "Store", key: str, output: BlockOutput, meta: Mapping[str, Any],
                data_holder: str | None = None) -> str | None:
    """Write ``output`` under ``key`` in ``store`` now, with ``meta`` in its manifest (see :func:`serialise_output`
    for ``data_holder``).

    Raises:
        CacheError: the entry cannot be written (see :meth:`Store.put`).

    Returns:
        str or None: the key of the entry that holds this output's dataset.
    """
    files, refs, holder = serialise_output(output, key, data_holder)
    store.put(key, files, meta={**meta, "refs": refs})
    return holder


def load_output(store: "Store", key: str,
                known_data: tuple[str, Any] | None = None) -> tuple[BlockOutput, str | None] | None:
    """Read the output under ``key``: ``(BlockOutput, data_holder_key)`` or None when absent/invalid.

    Only an entry that fails its checksums or its signature (see :meth:`Store.get`), holds a file that
    needs a type outside the trusted list (warned, :class:`UntrustedEntryWarning`), or whose referenced
    dataset entry is gone, reads as missing.

    Args:
        store (Store): the store.
        key (str): the entry's key.
        known_data (tuple, None): ``(holder_key, dataset)`` already in memory (the upstream's), used
            instead of reading that holder's Parquet again.

    Raises:
        CacheEntryUnreadableError: when a valid entry cannot be unpickled here, e.g. a Dask worker
            lacks the module of a user's class (``ImportError``, ``AttributeError``); it names the
            module and the key, and the entry is kept.
        CacheError: when the entry does not hold a BlockOutput.
    """
    got = store.get(key)
    if got is None:
        return None
    files, manifest = got
    try:
        if ARTEFACTS_ZLIB in files:
            output = cloudpickle.loads(zlib.decompress(files[ARTEFACTS_ZLIB]))
        else:
            output = safe_formats.decode(files, _BASE)
    except safe_formats.UnsafeContentError as exc:
        warnings.warn(f"Cache entry {key} in {store.root!r} is not read: {exc}; its stage will be recomputed.",
                      UntrustedEntryWarning, stacklevel=2)
        return None
    except Exception as exc:  # the bytes are what was written (checksums matched): keep the entry
        raise _unreadable(store, key, exc) from exc
    if not isinstance(output, BlockOutput):
        raise CacheError(f"Cache entry {key[:12]} does not hold a BlockOutput.")
    refs = manifest.get("meta", {}).get("refs", {})
    holder: str | None = None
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


def _unreadable(store: "Store", key: str, exc: Exception) -> CacheEntryUnreadableError:
    """The error that says why the valid entry of ``key`` cannot be loaded here, and what to do."""
    if isinstance(exc, ImportError):
        what = f"module {exc.name!r} cannot be imported here" if exc.name else f"an import failed ({exc})"
        hint = "install it (on every Dask worker) or make it importable"
    elif isinstance(exc, AttributeError):
        what = f"a name it refers to is missing here ({exc})"
        hint = "make the same version of that module importable (on every Dask worker)"
    else:
        what = f"unpickling failed ({type(exc).__name__}: {exc})"
        hint = "use the same library versions as the writer, or remove it with `python -m arlo_dag cache clear`"
    return CacheEntryUnreadableError(
        f"Cache entry {key} in {store.root!r} is valid but cannot be loaded: {what}. The entry is kept; {hint}.")
