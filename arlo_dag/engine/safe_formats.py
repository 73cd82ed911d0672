"""The files of a store entry in formats that run no code when read, pickle only for what has no such form.

:func:`encode` turns an object (a stage's output without its dataset, a budget point's state) into the
files of an entry, under a base name (``'artefacts'``, ``'state'``):

- **a tree of plain values** (``None``, bools, ints, floats, strings, lists, tuples, dicts, the
  dataclasses the caller names, and the leaves below) is written as ``<base>.json``: an FQI budget
  point (its regression targets and the generators' states) holds no pickle at all;
- anything else is a **pickle skeleton** ``<base>.pkl`` (cloudpickle) whose leaves below are
  references, not pickled bytes: the skeleton keeps the objects that have no safe form (a policy
  wrapper, an environment's spec, a torch module's class and settings);
- **the leaves**, in their own formats (:mod:`arlo_dag.engine.safe_leaves`): NumPy arrays (not of
  object dtype) in ``<base>.npz``, read without unpickling; torch tensors (plain, CPU, dense,
  whole-storage) in ``<base>.safetensors``; scikit-learn estimators as ``<base>.<i>.skops``
  (:mod:`skops.io`, read with the explicit trusted-type list :func:`trusted_type`: only ``sklearn.*``,
  ``numpy.*``, ``scipy.sparse.*`` and plain builtins; an estimator holding anything else stays in the
  skeleton; a forest's tree arrays in the ``.npz``); XGBoost models as XGBoost's own ``<base>.<i>.ubj``
  and CatBoost models as CatBoost's own ``<base>.<i>.cbm``, each with its constructor's params as JSON
  beside it (a model whose params are not JSON stays in the skeleton).

The same object reached twice is written once and read back as one object.  :func:`decode` reads
either form back; entries of older versions (one whole pickle, ``<base>.pkl``) read as before.  Which
format each file is in is :func:`arlo_dag.engine.store_files.format_of` of its name, which the store
writes into the entry's manifest.

A pickle skeleton still runs code when it is read: the store only reads an entry whose signature
verifies (:mod:`arlo_dag.engine.store_signing`).  The formats here make the large, common parts of an
entry (datasets, arrays, forests, network weights) safe and inspectable on their own, and an entry
without a ``.pkl`` file safe whoever wrote it.
"""

import dataclasses
import io
import json
import pickle
from collections.abc import Callable, Iterable, Mapping
from typing import IO, Any

import cloudpickle

from arlo_dag.engine.safe_leaves import Leaves, Loaded, UnsafeContentError, import_seconds, trusted_type

__all__ = ["encode", "decode", "holds_pickle", "trusted_type", "import_seconds", "UnsafeContentError"]


class _NotATree(Exception):
    """A value that is not a JSON tree (it goes into a pickle skeleton)."""


def _tree(v: Any, leaves: Leaves, classes: tuple[type, ...], seen: set[int]) -> Any:
    """``v`` as JSON-able values (tags ``{'__t__': ...}`` for tuples, dicts with other keys, dataclasses and
    leaves); raises _NotATree for anything else, or a list or dict reached twice (pickle keeps identity)."""
    cls = type(v)
    if v is None or cls in (bool, int, float, str):
        return v
    if cls in (list, dict):
        if id(v) in seen:
            raise _NotATree
        seen.add(id(v))
        if cls is list:
            return [_tree(x, leaves, classes, seen) for x in v]
        if all(type(k) is str for k in v) and "__t__" not in v:
            return {k: _tree(x, leaves, classes, seen) for k, x in v.items()}
        return {"__t__": "items", "v": [[_tree(k, leaves, classes, seen), _tree(x, leaves, classes, seen)]
                                        for k, x in v.items()]}
    if cls is tuple:
        return {"__t__": "tuple", "v": [_tree(x, leaves, classes, seen) for x in v]}
    if cls in classes:
        return {"__t__": "class", "name": cls.__name__,
                "v": {f.name: _tree(getattr(v, f.name), leaves, classes, seen) for f in dataclasses.fields(v)}}
    if cls.__module__ == "numpy" and cls.__name__ != "ndarray" and getattr(v, "ndim", None) == 0 \
            and not v.dtype.hasobject:  # a numpy scalar: a 0-d array, read back as the scalar
        import numpy as np

        scalar = leaves.ref(np.asarray(v))  # an array without objects: always a leaf
        if scalar is None:
            raise _NotATree
        return {"__t__": "scalar", "v": list(scalar)}
    ref = leaves.ref(v)
    if ref is None:
        raise _NotATree
    return {"__t__": "ref", "v": list(ref)}


class _Pickler(cloudpickle.CloudPickler):  # type: ignore[misc]  # cloudpickle is read as Any
    """cloudpickle whose leaves are references (and with the caller's reducers)."""

    def __init__(self, file: IO[bytes], leaves: "Leaves | _NoLeaves", reducers: Mapping[type, Callable[[Any], Any]]) -> None:
        super().__init__(file, protocol=cloudpickle.DEFAULT_PROTOCOL)
        self._leaves, self._reducers = leaves, reducers

    def persistent_id(self, obj: Any) -> Any:
        return self._leaves.ref(obj)

    def reducer_override(self, obj: Any) -> Any:
        reduce = self._reducers.get(type(obj))
        if reduce is not None:
            return reduce(obj)
        return super().reducer_override(obj)


def encode(obj: Any, base: str, reducers: Mapping[type, Callable[[Any], Any]] | None = None,
           classes: Iterable[type] = ()) -> dict[str, bytes]:
    """The files of ``obj`` under ``base`` (see the module docstring).

    Args:
        obj: what to write.
        base (str): the files' base name (``'artefacts'`` gives ``artefacts.json`` or ``artefacts.pkl``,
            ``artefacts.npz``...).
        reducers (dict, None): ``{type: reduce(obj) -> (rebuild, args)}`` used by the pickle skeleton
            (:func:`arlo_dag.engine.point_sink.register_point_reducer`); None: none.
        classes (tuple, ()): dataclasses that may appear in a JSON tree (by name; :func:`decode` must get
            the same ones).

    Returns:
        dict[str, bytes]: the files (one whole pickle, as before, when a leaf's own format fails: a stage's
        result is never lost to its format).

    Raises:
        Exception: what pickling raises for an object that cannot be pickled at all.
    """
    leaves = Leaves(base)
    try:
        try:
            text = json.dumps(_tree(obj, leaves, tuple(classes), set()), separators=(",", ":"))
            files = {f"{base}.json": text.encode()}
        except _NotATree:
            leaves = Leaves(base)
            files = {f"{base}.pkl": _pickled(obj, leaves, reducers)}
        files.update(leaves.files())
    except Exception:  # noqa: BLE001 - a leaf's format failed (a library's own error): one whole pickle
        files = {f"{base}.pkl": _pickled(obj, None, reducers)}
    return files


class _NoLeaves:
    """Leaves that take nothing: a whole pickle."""

    def ref(self, obj: Any) -> None:
        """None: ``obj`` is pickled in place."""
        return None


def _pickled(obj: Any, leaves: Leaves | None, reducers: Mapping[type, Callable[[Any], Any]] | None) -> bytes:
    buf = io.BytesIO()
    _Pickler(buf, leaves or _NoLeaves(), reducers or {}).dump(obj)
    return buf.getvalue()


def holds_pickle(files: Mapping[str, bytes], base: str) -> bool:
    """True when the encoding of ``base`` in ``files`` has a pickle (which runs code when read)."""
    return f"{base}.pkl" in files


def _untree(v: Any, loaded: Loaded, classes: Mapping[str, type]) -> Any:
    if type(v) is list:
        return [_untree(x, loaded, classes) for x in v]
    if type(v) is not dict:
        return v
    tag = v.get("__t__")
    if tag is None:
        return {k: _untree(x, loaded, classes) for k, x in v.items()}
    if tag == "tuple":
        return tuple(_untree(x, loaded, classes) for x in v["v"])
    if tag == "items":
        return {_untree(k, loaded, classes): _untree(x, loaded, classes) for k, x in v["v"]}
    if tag == "class":
        cls = classes.get(str(v.get("name")))
        if cls is None:
            raise UnsafeContentError(f"the entry names a class outside the trusted list: {v.get('name')!r:.60}")
        return cls(**{k: _untree(x, loaded, classes) for k, x in v["v"].items()})
    if tag == "scalar":
        return loaded.get(v["v"])[()]
    if tag == "ref":
        return loaded.get(v["v"])
    raise UnsafeContentError(f"unknown tag {tag!r:.40} in the entry's JSON")


class _Unpickler(pickle.Unpickler):
    """An unpickler whose persistent ids are the entry's leaves."""

    def __init__(self, file: IO[bytes], loaded: Loaded) -> None:
        super().__init__(file)
        self._loaded = loaded

    def persistent_load(self, pid: Any) -> Any:
        return self._loaded.get(pid)


def decode(files: Mapping[str, bytes], base: str, classes: Iterable[type] = ()) -> Any:
    """The object :func:`encode` wrote under ``base`` in ``files`` (or an older entry's whole pickle).

    Args:
        files (dict[str, bytes]): the entry's files.
        base (str): their base name.
        classes (tuple, ()): the dataclasses a JSON tree may name (as given to :func:`encode`).

    Raises:
        UnsafeContentError: a file needs a type outside the trusted list, names an unknown class, or
            refers to a file the entry does not hold.
        KeyError: the entry holds no encoding under ``base``.
        Exception: what unpickling the skeleton raises (a module missing here...).
    """
    loaded = Loaded(files, base)
    if f"{base}.json" in files:
        return _untree(json.loads(files[f"{base}.json"]), loaded, {c.__name__: c for c in classes})
    return _Unpickler(io.BytesIO(files[f"{base}.pkl"]), loaded).load()
