"""The leaves of an entry's encoding (:mod:`arlo_dag.engine.safe_formats`): arrays, torch tensors,
scikit-learn estimators, XGBoost and CatBoost models, each written in a format that runs no code when
read, and read back.

- NumPy arrays (not of object dtype) go to one ``<base>.npz`` (``np.savez``); it is read without
  unpickling (:func:`_read_npz`: an object dtype is refused) and each array handed out is a writable copy,
  as a pickle gives it;
- torch tensors (plain, CPU, dense, whole-storage leaves) to ``<base>.safetensors``;
- scikit-learn estimators whose state is plain values and arrays (forests, trees, linear models) to
  ``<base>.<i>.sklearn.json`` (:mod:`arlo_dag.engine.sklearn_state`: no library to import to read them),
  the others to ``<base>.<i>.skops``, read by :mod:`skops.io` with an explicit trusted-type
  list (:func:`trusted_type`); a tree or a forest of trees is written without its ``Tree`` objects, whose
  arrays go to the ``.npz`` and are rebuilt through scikit-learn's own ``Tree.__setstate__`` (a forest then
  loads faster than from a pickle, where skops' own arrays would load three times slower);
- XGBoost models to XGBoost's ``<base>.<i>.ubj``, CatBoost models to CatBoost's ``<base>.<i>.cbm``, with
  their constructor's params in ``<name>.json``; only the classes named here are rebuilt.
"""

import importlib
import io
import json
import os
import re
import sys
import tempfile
import time
import zipfile
from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any

from arlo_dag.core.errors import CacheError
from arlo_dag.core.session import current_session
from arlo_dag.engine import sklearn_state

__all__ = ["Leaves", "Loaded", "UnsafeContentError", "trusted_type", "import_seconds"]

_IMPORTS = current_session().memo("engine.safe_leaves.imports", kind="state", seconds=0.0)  # process state: seconds spent importing the writers' libraries


def _lib(name: str) -> ModuleType:
    """The module ``name``, imported now if it was not (that first import timed: :func:`import_seconds`)."""
    module = sys.modules.get(name)
    if module is None:
        t = time.perf_counter()
        module = importlib.import_module(name)
        _IMPORTS["seconds"] += time.perf_counter() - t
    return module


def import_seconds() -> float:
    """Seconds this process has spent importing the libraries the formats are written with (skops,
    safetensors): a one-time cost that timings of an entry's serialisation leave out (the store policy)."""
    return float(_IMPORTS["seconds"])

_TRUSTED_MODULES = ("sklearn.", "numpy.", "scipy.sparse.")
_TRUSTED_BUILTINS = {"dict", "list", "tuple", "str", "int", "float", "bool", "NoneType", "slice", "set", "frozenset",
                     "bytes", "complex", "type"}
_XGB = {"XGBRegressor", "XGBClassifier", "XGBRanker", "XGBRFRegressor", "XGBRFClassifier", "XGBModel"}
_CATBOOST = {"CatBoostRegressor", "CatBoostClassifier", "CatBoostRanker", "CatBoost"}
_TORCH_DTYPES = ("float16", "bfloat16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "bool")


class UnsafeContentError(CacheError):
    """An entry's file would need a type outside the trusted list (or an unknown class) to be read."""


def trusted_type(name: str) -> bool:
    """True for a type that a ``.skops`` file may hold: ``sklearn.*``, ``numpy.*``, ``scipy.sparse.*``
    and the plain builtins (dict, list, str, numbers...).

    Args:
        name (str): a fully qualified type name, as :func:`skops.io.get_untrusted_types` gives it.
    """
    module, _, cls = name.rpartition(".")
    return module == "numpy" or name.startswith(_TRUSTED_MODULES) or (module == "builtins" and cls in _TRUSTED_BUILTINS)


_SKOPS_TYPE = re.compile(rb'"__class__": "([^"\\]+)",\s*"__module__": "([^"\\]+)"')


def _skops_named(blob: bytes) -> set[str]:
    """The types a ``.skops`` file names as skops writes them (a fast scan of its schema: a type written
    otherwise is not found, so it is not trusted, and skops' own audit refuses the file)."""
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        schema = zf.read("schema.json")
    return {f"{m.decode()}.{c.decode()}" for c, m in _SKOPS_TYPE.findall(schema)}


def _skops_types(blob: bytes) -> set[str]:
    """The fully qualified names of the types and functions a ``.skops`` file refers to (from its schema)."""
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        schema = json.loads(zf.read("schema.json"))
    names: set[str] = set()
    todo = [schema]
    while todo:
        node = todo.pop()
        if isinstance(node, dict):
            if isinstance(node.get("__module__"), str) and isinstance(node.get("__class__"), str):
                names.add(f"{node['__module__']}.{node['__class__']}")
            todo.extend(node.values())
        elif isinstance(node, list):
            todo.extend(node)
    return names


def _saved_model(obj: Any, suffix: str) -> bytes:
    """The bytes of ``obj.save_model(path)`` (XGBoost and CatBoost write model files, not bytes)."""
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, f"model{suffix}")
        obj.save_model(path)
        with open(path, "rb") as fh:
            return fh.read()





class Leaves:
    """The leaves taken out of an object as it is encoded, and the files they go to.

    Args:
        base (str): the files' base name (``'artefacts'``).
    """

    def __init__(self, base: str) -> None:
        self.base = base
        self.arrays: dict[str, Any] = {}
        self.tensors: dict[str, Any] = {}
        self.blobs: dict[str, bytes] = {}
        self.refs: dict[int, tuple[Any, ...]] = {}  # id(obj) -> its reference
        self._alive: list[Any] = []  # the objects taken, kept alive so that their ids stay unique
        self._storages: set[int] = set()  # the data pointers of the tensors taken (safetensors refuses shared memory)

    def ref(self, obj: Any) -> tuple[Any, ...] | None:
        """The reference of ``obj`` when it is a leaf (written here once), else None."""
        found = self.refs.get(id(obj))
        if found is not None:
            return found
        found = self._take(obj)
        if found is not None:
            self.refs[id(obj)] = found
            self._alive.append(obj)
        return found

    def _take(self, obj: Any) -> tuple[Any, ...] | None:
        """The reference of ``obj`` when it is a kind of leaf this class writes (an array, a tensor, an
        estimator, a boosted model), now taken; else None."""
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
            return self._sklearn(obj) or self._skops(obj)
        if module.startswith("xgboost.") and cls.__name__ in _XGB | {"Booster"}:
            return self._model(obj, "xgb", ".ubj")
        if module.startswith("catboost") and cls.__name__ in _CATBOOST:
            return self._model(obj, "cbm", ".cbm")
        return None

    def _tensor(self, t: Any) -> tuple[Any, ...] | None:
        """A CPU tensor that safetensors can write as it is (else None: it stays in the skeleton)."""
        ok = (t.layout == sys.modules["torch"].strided and t.device.type == "cpu" and t.is_leaf
              and str(t.dtype).rpartition(".")[2] in _TORCH_DTYPES and t.is_contiguous() and t.storage_offset() == 0
              and t.untyped_storage().nbytes() == t.numel() * t.element_size() and not getattr(t, "__dict__", None))
        if not ok or (t.numel() and t.data_ptr() in self._storages):
            return None  # a second tensor on the same memory stays in the skeleton, as pickle would copy it
        if t.numel():
            self._storages.add(t.data_ptr())
        name = f"t{len(self.tensors)}"
        self.tensors[name] = t.detach()
        return ("torch", name, type(t).__name__ == "Parameter", bool(t.requires_grad))

    def _sklearn(self, est: Any) -> tuple[Any, ...] | None:
        """An estimator whose state is plain values and arrays, as JSON (:mod:`arlo_dag.engine.sklearn_state`:
        no skops to import); None when its state holds something else (then skops writes it)."""
        shell, where, trees = _without_trees(est)
        taken: list[tuple[str, Any]] = []

        def add(array: Any) -> str:
            taken.append((f"a{len(self.arrays) + len(taken)}", array))
            return taken[-1][0]

        try:
            text = sklearn_state.encode(shell, add)
        except sklearn_state.NotPlain:
            return None
        self.arrays.update(taken)
        name = f"{self.base}.{len(self.refs)}.sklearn.json"
        self.blobs[name] = text.encode()
        return ("sklearn", name, where, json.dumps(self._tree_specs(trees)))

    def _tree_specs(self, trees: Sequence[Any]) -> list[list[Any]]:
        """Each tree's arrays put in the .npz; its sizes, as the reference holds them."""
        specs = []
        for tree in trees:
            state = tree.__getstate__()
            names: list[str] = []
            for array in (state["nodes"], state["values"], tree.n_classes):
                names.append(f"a{len(self.arrays)}")
                self.arrays[names[-1]] = array
            specs.append([*names, int(tree.n_features), int(tree.n_outputs), int(state["max_depth"]),
                          int(state["node_count"])])
        return specs

    def _skops(self, est: Any) -> tuple[Any, ...] | None:
        """An estimator that skops writes with trusted types only (else None: it stays in the skeleton)."""
        shell, where, trees = _without_trees(est)
        try:
            blob = _lib("skops.io").dumps(shell)
            if not all(trusted_type(n) for n in _skops_types(blob)):
                return None
        except Exception:  # noqa: BLE001 - an estimator skops cannot write: it stays in the skeleton
            return None
        name = f"{self.base}.{len(self.refs)}.skops"
        self.blobs[name] = blob
        return ("skops", name, where, json.dumps(self._tree_specs(trees)))

    def _model(self, model: Any, kind: str, suffix: str) -> tuple[Any, ...] | None:
        """An XGBoost or CatBoost model in its own file format (``kind`` 'xgb' or 'cbm', file ending
        ``suffix``), with its class and params beside it; None when it cannot be written so."""
        cls = type(model).__name__
        params: dict[str, Any] = {}
        try:
            if cls == "Booster":
                blob = bytes(model.save_raw("ubj"))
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

    def files(self) -> dict[str, bytes]:
        """The files the leaves taken go to: the ``.npz`` of arrays, the ``.safetensors`` of tensors, the
        estimators' and models' own files."""
        out: dict[str, bytes] = {}
        if self.arrays:
            import numpy as np

            buf = io.BytesIO()
            np.savez(buf, **self.arrays)
            out[f"{self.base}.npz"] = buf.getvalue()
        if self.tensors:
            out[f"{self.base}.safetensors"] = _lib("safetensors.torch").save(self.tensors)
        out.update(self.blobs)
        return out


def _without_trees(est: Any) -> tuple[Any, str, list[Any]]:
    """``(shell, where, trees)``: for a scikit-learn tree (``where`` 'tree') or a forest of them ('forest'), a
    shallow copy without its ``Tree`` objects (None in their place; skops writes it in a few kB) and the
    trees, written as arrays (read back as fast as a pickle); ``(est, '', [])`` for another estimator."""
    tree_cls = getattr(sys.modules.get("sklearn.tree._tree"), "Tree", None)
    if tree_cls is None:
        return est, "", []

    def bare(obj: Any) -> Any:
        shell = object.__new__(type(obj))
        shell.__dict__.update(obj.__dict__)
        shell.tree_ = None
        return shell

    if type(getattr(est, "tree_", None)) is tree_cls:
        return bare(est), "tree", [est.tree_]
    subs = getattr(est, "estimators_", None)
    if type(subs) is list and subs and all(type(getattr(e, "tree_", None)) is tree_cls for e in subs):
        shell = object.__new__(type(est))
        shell.__dict__.update(est.__dict__)
        shell.estimators_ = [bare(e) for e in subs]
        return shell, "forest", [e.tree_ for e in subs]
    return est, "", []


def _read_npz(blob: bytes) -> dict[str, Any]:
    """``{name: array}`` of an ``.npz`` file, never unpickling (an object dtype is refused).  The members
    that ``np.savez`` stores uncompressed are read-only views of ``blob`` (no copy: the caller copies what
    it hands out); others are read with ``np.lib.format.read_array(..., allow_pickle=False)``."""
    import numpy as np

    fmt = np.lib.format
    out: dict[str, Any] = {}
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        for info in zf.infolist():
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            start = info.header_offset
            local = blob[start:start + 30]
            array = None
            if info.compress_type == zipfile.ZIP_STORED and local[:4] == b"PK\x03\x04":
                data = start + 30 + int.from_bytes(local[26:28], "little") + int.from_bytes(local[28:30], "little")
                head = io.BytesIO(blob[data:data + min(info.file_size, 2**16 + 16)])
                version = fmt.read_magic(head)
                if version in ((1, 0), (2, 0)):
                    read = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
                    shape, fortran, dtype = read(head)
                    count = int(np.prod(shape, dtype=np.int64))
                    offset = data + head.tell()
                    if dtype.hasobject or offset + count * dtype.itemsize > data + info.file_size:
                        raise UnsafeContentError(f"the array {name!r:.40} holds objects or overruns its file")
                    if dtype.itemsize:
                        array = np.frombuffer(blob, dtype=dtype, count=count, offset=offset)
                        array = array.reshape(shape[::-1]).T if fortran else array.reshape(shape)
            if array is None:
                with zf.open(info) as fh:
                    try:
                        array = fmt.read_array(fh, allow_pickle=False)
                    except ValueError as exc:
                        raise UnsafeContentError(f"the array {name!r:.40} cannot be read safely: {exc}") from exc
            out[name] = array
    return out


class Loaded:
    """The leaves of an encoding, each read once, on demand.

    Args:
        files (dict[str, bytes]): the entry's files.
        base (str): their base name.
    """

    def __init__(self, files: Mapping[str, bytes], base: str) -> None:
        self.files, self.base = files, base
        self.done: dict[tuple[Any, ...], Any] = {}
        self._npz: dict[str, Any] | None = None
        self._tensors: dict[str, Any] | None = None

    def get(self, ref: Sequence[Any]) -> Any:
        """The leaf of the reference ``ref`` (read on first use).

        Raises:
            UnsafeContentError: it names a file or array the entry does not hold, or a kind or class
                outside the trusted list.
        """
        key = tuple(ref)
        if key not in self.done:
            self.done[key] = self._load(key)
        return self.done[key]

    def _file(self, name: object) -> bytes:
        if not isinstance(name, str) or name not in self.files:
            raise UnsafeContentError(f"the entry refers to a file {name!r:.80} it does not hold")
        return self.files[name]

    def _load(self, ref: tuple[Any, ...]) -> Any:
        kind = ref[0]
        if kind == "npy":
            return self._array(ref[1]).copy(order="K")  # writable and aligned, as a pickle gives it
        if kind == "torch":
            import torch

            if self._tensors is None:
                from safetensors.torch import load

                self._tensors = load(self._file(f"{self.base}.safetensors"))
            tensor = self._tensors[ref[1]]
            return torch.nn.Parameter(tensor, requires_grad=ref[3]) if ref[2] else tensor.requires_grad_(ref[3])
        if kind in ("skops", "sklearn"):
            est = self._skops_estimator(ref[1]) if kind == "skops" else self._sklearn_estimator(ref[1])
            if len(ref) > 2 and ref[2]:
                trees = [self._tree(spec) for spec in json.loads(ref[3])]
                for holder, tree in zip([est] if ref[2] == "tree" else est.estimators_, trees, strict=True):
                    holder.tree_ = tree
            return est
        if kind in ("xgb", "cbm"):
            return self._model(kind, ref[1])
        raise UnsafeContentError(f"unknown kind of stored leaf {kind!r:.40}")

    def _skops_estimator(self, name: str) -> Any:
        import skops.io

        blob = self._file(name)
        names = _skops_named(blob)
        refused = sorted(n for n in names if not trusted_type(n))
        if refused:
            raise UnsafeContentError(f"{name} holds types outside the trusted list: {refused[:5]}")
        return skops.io.loads(blob, trusted=sorted(names))

    def _sklearn_estimator(self, name: str) -> Any:
        try:
            return sklearn_state.decode(self._file(name).decode(), lambda a: self._array(a).copy(order="K"))
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            raise UnsafeContentError(f"{name} cannot be read as a scikit-learn estimator: {exc}") from exc

    def _array(self, name: str) -> Any:
        """The array ``name`` of the entry's ``.npz``, as stored (possibly a read-only view)."""
        if self._npz is None:
            self._npz = _read_npz(self._file(f"{self.base}.npz"))
        if name not in self._npz:
            raise UnsafeContentError(f"the entry refers to an array {name!r:.40} it does not hold")
        return self._npz[name]

    def _tree(self, spec: Sequence[Any]) -> Any:
        """A scikit-learn ``Tree`` from its arrays (``[nodes, values, n_classes, n_features, n_outputs,
        max_depth, node_count]``), checked by scikit-learn's own ``__setstate__``."""
        import numpy as np
        from sklearn.tree._tree import Tree

        nodes, values, n_classes = (self._array(n) for n in spec[:3])  # copied by __setstate__
        tree = Tree(int(spec[3]), np.ascontiguousarray(n_classes, dtype=np.intp), int(spec[4]))
        tree.__setstate__({"max_depth": int(spec[5]), "node_count": int(spec[6]), "nodes": nodes, "values": values})
        return tree

    def _model(self, kind: str, name: str) -> Any:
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
