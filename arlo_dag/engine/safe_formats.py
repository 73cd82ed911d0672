"""The files of a store entry in formats that run no code when read, pickle only for what has no such form.

:func:`encode` turns an object (a stage's output without its dataset, a budget point's state) into the
files of an entry, under a base name (``'artefacts'``, ``'state'``):

- **a tree of plain values** (``None``, bools, ints, floats, strings, lists, tuples, dicts, the
  dataclasses the caller names, and the leaves below) is written as ``<base>.json``: an FQI budget
  point (its regression targets and the generators' states) holds no pickle at all;
- anything else is a **pickle skeleton** ``<base>.pkl`` (cloudpickle) whose leaves below are
  references, not pickled bytes: the skeleton keeps the objects that have no safe form (a policy
  wrapper, an environment's spec, a torch module's class and settings);
- **the leaves**, in their own formats: NumPy arrays (not of object dtype) in ``<base>.npz``, read with
  ``allow_pickle=False``; torch tensors (plain, CPU, dense, whole-storage) in ``<base>.safetensors``;
  scikit-learn estimators as ``<base>.<i>.skops`` (:mod:`skops.io`, read with the explicit trusted-type
  list :func:`trusted_type`: only ``sklearn.*``, ``numpy.*``, ``scipy.sparse.*`` and plain builtins; an
  estimator holding anything else stays in the skeleton); XGBoost models as XGBoost's own
  ``<base>.<i>.ubj`` and CatBoost models as CatBoost's own ``<base>.<i>.cbm``, each with its
  constructor's params as JSON beside it (a model whose params are not JSON stays in the skeleton).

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
import os
import pickle
import re
import sys
import tempfile
import zipfile

import cloudpickle

from arlo_dag.core.errors import CacheError

__all__ = ["encode", "decode", "holds_pickle", "trusted_type", "UnsafeContentError"]

_TRUSTED_MODULES = ("sklearn.", "numpy.", "scipy.sparse.")
_TRUSTED_BUILTINS = {"dict", "list", "tuple", "str", "int", "float", "bool", "NoneType", "slice", "set", "frozenset",
                     "bytes", "complex", "type"}
_XGB = {"XGBRegressor", "XGBClassifier", "XGBRanker", "XGBRFRegressor", "XGBRFClassifier", "XGBModel"}
_CATBOOST = {"CatBoostRegressor", "CatBoostClassifier", "CatBoostRanker", "CatBoost"}
_TORCH_DTYPES = ("float16", "bfloat16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "bool")


class UnsafeContentError(CacheError):
    """An entry's file would need a type outside the trusted list (or an unknown class) to be read."""


def trusted_type(name):
    """True for a type that a ``.skops`` file may hold: ``sklearn.*``, ``numpy.*``, ``scipy.sparse.*``
    and the plain builtins (dict, list, str, numbers...).

    Args:
        name (str): a fully qualified type name, as :func:`skops.io.get_untrusted_types` gives it.
    """
    module, _, cls = name.rpartition(".")
    return module == "numpy" or name.startswith(_TRUSTED_MODULES) or (module == "builtins" and cls in _TRUSTED_BUILTINS)


_SKOPS_TYPE = re.compile(rb'"__class__": "([^"\\]+)",\s*"__module__": "([^"\\]+)"')


def _skops_named(blob):
    """The types a ``.skops`` file names as skops writes them (a fast scan of its schema: a type written
    otherwise is not found, so it is not trusted, and skops' own audit refuses the file)."""
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        schema = zf.read("schema.json")
    return {f"{m.decode()}.{c.decode()}" for c, m in _SKOPS_TYPE.findall(schema)}


def _skops_types(blob):
    """The fully qualified names of the types and functions a ``.skops`` file refers to (from its schema)."""
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        schema = json.loads(zf.read("schema.json"))
    names, todo = set(), [schema]
    while todo:
        node = todo.pop()
        if isinstance(node, dict):
            if isinstance(node.get("__module__"), str) and isinstance(node.get("__class__"), str):
                names.add(f"{node['__module__']}.{node['__class__']}")
            todo.extend(node.values())
        elif isinstance(node, list):
            todo.extend(node)
    return names


def _saved_model(obj, suffix):
    """The bytes of ``obj.save_model(path)`` (XGBoost and CatBoost write model files, not bytes)."""
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, f"model{suffix}")
        obj.save_model(path)
        with open(path, "rb") as fh:
            return fh.read()


class _Leaves:
    """The leaves taken out of an object as it is encoded, and the files they go to."""

    def __init__(self, base):
        self.base, self.arrays, self.tensors, self.blobs = base, {}, {}, {}
        self.refs, self._alive = {}, []  # id(obj) -> its reference (objects kept alive: ids stay unique)

    def ref(self, obj):
        """The reference of ``obj`` when it is a leaf (written here once), else None."""
        found = self.refs.get(id(obj))
        if found is not None:
            return found
        found = self._take(obj)
        if found is not None:
            self.refs[id(obj)] = found
            self._alive.append(obj)
        return found

    def _take(self, obj):
        cls = type(obj)
        module = cls.__module__
        if module == "numpy" and cls.__name__ == "ndarray":
            if obj.dtype.hasobject:
                return None
            name = f"a{len(self.arrays)}"
            self.arrays[name] = obj
            return ("npy", name)
        if (module, cls.__name__) in (("torch", "Tensor"), ("torch.nn.parameter", "Parameter")):
            return self._tensor(obj)
        if module.startswith("sklearn.") and hasattr(obj, "get_params"):
            return self._skops(obj)
        if module.startswith("xgboost.") and cls.__name__ in _XGB | {"Booster"}:
            return self._model(obj, "xgb", ".ubj")
        if module.startswith("catboost") and cls.__name__ in _CATBOOST:
            return self._model(obj, "cbm", ".cbm")
        return None

    def _tensor(self, t):
        ok = (t.layout == sys.modules["torch"].strided and t.device.type == "cpu" and t.is_leaf
              and str(t.dtype).rpartition(".")[2] in _TORCH_DTYPES and t.is_contiguous() and t.storage_offset() == 0
              and t.untyped_storage().nbytes() == t.numel() * t.element_size() and not getattr(t, "__dict__", None))
        if not ok:
            return None
        name = f"t{len(self.tensors)}"
        self.tensors[name] = t.detach()
        return ("torch", name, type(t).__name__ == "Parameter", bool(t.requires_grad))

    def _skops(self, est):
        import skops.io

        try:
            blob = skops.io.dumps(est)
            if not all(trusted_type(n) for n in _skops_types(blob)):
                return None
        except Exception:  # noqa: BLE001 - an estimator skops cannot write: it stays in the skeleton
            return None
        name = f"{self.base}.{len(self.refs)}.skops"
        self.blobs[name] = blob
        return ("skops", name)

    def _model(self, model, kind, suffix):
        cls = type(model).__name__
        try:
            if cls == "Booster":
                blob, params = bytes(model.save_raw("ubj")), {}
            else:
                params = model.get_params()
                json.dumps(params)  # a model whose params are not plain values stays in the skeleton
                blob = _saved_model(model, suffix)
        except Exception:  # noqa: BLE001 - every library has its own errors: the skeleton takes it
            return None
        name = f"{self.base}.{len(self.refs)}{suffix}"
        self.blobs[name] = blob
        self.blobs[f"{name}.json"] = json.dumps({"class": cls, "params": params}).encode()
        return (kind, name)

    def files(self):
        out = {}
        if self.arrays:
            import numpy as np

            buf = io.BytesIO()
            np.savez(buf, **self.arrays)
            out[f"{self.base}.npz"] = buf.getvalue()
        if self.tensors:
            from safetensors.torch import save

            out[f"{self.base}.safetensors"] = save(self.tensors)
        out.update(self.blobs)
        return out


class _NotATree(Exception):
    pass


def _tree(v, leaves, classes, seen):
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

        return {"__t__": "scalar", "v": list(leaves.ref(np.asarray(v)))}
    ref = leaves.ref(v)
    if ref is None:
        raise _NotATree
    return {"__t__": "ref", "v": list(ref)}


class _Pickler(cloudpickle.CloudPickler):
    """cloudpickle whose leaves are references (and with the caller's reducers)."""

    def __init__(self, file, leaves, reducers):
        super().__init__(file, protocol=cloudpickle.DEFAULT_PROTOCOL)
        self._leaves, self._reducers = leaves, reducers

    def persistent_id(self, obj):
        return self._leaves.ref(obj)

    def reducer_override(self, obj):
        reduce = self._reducers.get(type(obj))
        if reduce is not None:
            return reduce(obj)
        return super().reducer_override(obj)


def encode(obj, base, reducers=None, classes=()):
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
        dict[str, bytes]: the files.
    """
    leaves = _Leaves(base)
    try:
        text = json.dumps(_tree(obj, leaves, tuple(classes), set()), separators=(",", ":"))
        files = {f"{base}.json": text.encode()}
    except _NotATree:
        leaves = _Leaves(base)
        buf = io.BytesIO()
        _Pickler(buf, leaves, reducers or {}).dump(obj)
        files = {f"{base}.pkl": buf.getvalue()}
    files.update(leaves.files())
    return files


def holds_pickle(files, base):
    """True when the encoding of ``base`` in ``files`` has a pickle (which runs code when read)."""
    return f"{base}.pkl" in files


class _Loaded:
    """The leaves of an encoding, each read once, on demand."""

    def __init__(self, files, base):
        self.files, self.base, self.done, self._npz, self._tensors = files, base, {}, None, None

    def get(self, ref):
        ref = tuple(ref)
        if ref not in self.done:
            self.done[ref] = self._load(ref)
        return self.done[ref]

    def _file(self, name):
        if not isinstance(name, str) or name not in self.files:
            raise UnsafeContentError(f"the entry refers to a file {name!r:.80} it does not hold")
        return self.files[name]

    def _load(self, ref):
        kind = ref[0]
        if kind == "npy":
            if self._npz is None:
                import numpy as np

                with np.load(io.BytesIO(self._file(f"{self.base}.npz")), allow_pickle=False) as npz:
                    self._npz = {k: npz[k] for k in npz.files}
            return self._npz[ref[1]]
        if kind == "torch":
            import torch

            if self._tensors is None:
                from safetensors.torch import load

                self._tensors = load(self._file(f"{self.base}.safetensors"))
            tensor = self._tensors[ref[1]]
            return torch.nn.Parameter(tensor, requires_grad=ref[3]) if ref[2] else tensor.requires_grad_(ref[3])
        if kind == "skops":
            import skops.io

            blob = self._file(ref[1])
            names = _skops_named(blob)
            refused = sorted(n for n in names if not trusted_type(n))
            if refused:
                raise UnsafeContentError(f"{ref[1]} holds types outside the trusted list: {refused[:5]}")
            return skops.io.loads(blob, trusted=sorted(names))
        if kind in ("xgb", "cbm"):
            return self._model(kind, ref[1])
        raise UnsafeContentError(f"unknown kind of stored leaf {kind!r:.40}")

    def _model(self, kind, name):
        spec = json.loads(self._file(f"{name}.json"))
        cls, blob = spec.get("class"), self._file(name)
        if kind == "xgb" and cls in _XGB | {"Booster"}:
            import xgboost

            model = xgboost.Booster() if cls == "Booster" else getattr(xgboost, cls)(**spec.get("params", {}))
            model.load_model(bytearray(blob))
            if cls != "Booster":
                model.set_params(**spec.get("params", {}))  # load_model fills in defaults (base_score...)
            return model
        if kind == "cbm" and cls in _CATBOOST:
            import catboost

            model = getattr(catboost, cls)(**spec.get("params", {}))
            model.load_model(blob=blob)
            return model
        raise UnsafeContentError(f"{name} names a model class outside the trusted list: {cls!r:.60}")


def _untree(v, loaded, classes):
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
        cls = classes.get(v.get("name"))
        if cls is None:
            raise UnsafeContentError(f"the entry names a class outside the trusted list: {v.get('name')!r:.60}")
        return cls(**{k: _untree(x, loaded, classes) for k, x in v["v"].items()})
    if tag == "scalar":
        return loaded.get(v["v"])[()]
    if tag == "ref":
        return loaded.get(v["v"])
    raise UnsafeContentError(f"unknown tag {tag!r:.40} in the entry's JSON")


class _Unpickler(pickle.Unpickler):
    def __init__(self, file, loaded):
        super().__init__(file)
        self._loaded = loaded

    def persistent_load(self, pid):
        return self._loaded.get(pid)


def decode(files, base, classes=()):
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
    loaded = _Loaded(files, base)
    if f"{base}.json" in files:
        return _untree(json.loads(files[f"{base}.json"]), loaded, {c.__name__: c for c in classes})
    return _Unpickler(io.BytesIO(files[f"{base}.pkl"]), loaded).load()
