"""Content hashing for cache keys (DESIGN.md "Cache key").

:func:`hash_value` gives a stable sha256 of a value built from what it *is*, never from its pickle
bytes (those change between runs):

- JSON scalars, lists, tuples, dicts (keys sorted), sets: canonically;
- numpy arrays and scalars: dtype, shape and bytes;
- classes and functions: qualified name plus source code (so a user's network class defined inside
  ``if __name__ == '__main__':`` hashes the same in every run);
- scikit-learn style estimators: class plus ``get_params()`` (plus fitted ``*_`` attributes);
- objects that define ``__arlo_hash__()``: what it returns (EnvSpec, datasets, metrics, blocks);
- other objects: their class plus their ``__dict__``, recursively.

A value that cannot be hashed this way raises :class:`Unhashable`; the engine then runs the stage
without caching it and says so once.
"""

import hashlib
import inspect
import json
import math
import types

import numpy as np

__all__ = ["hash_value", "stage_key", "Unhashable", "callable_identity"]

_MAX_DEPTH = 40


class Unhashable(Exception):
    """A value has no stable content hash."""


def callable_identity(obj):
    """``module.qualname`` plus the sha256 of the source (or of the bytecode when there is no source)."""
    name = f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', getattr(obj, '__name__', '?'))}"
    try:
        src = inspect.getsource(obj)
    except (OSError, TypeError):
        code = getattr(obj, "__code__", None)
        if code is not None:
            src = code.co_code.hex() + repr(code.co_consts)
        elif isinstance(obj, type) and obj.__module__ in ("builtins",):
            src = ""
        elif isinstance(obj, type) or callable(obj):
            src = ""  # a compiled extension class or builtin: its name identifies it
        else:
            raise Unhashable(f"no source for {name}") from None
    return name, hashlib.sha256(src.encode()).hexdigest()


def _canon(value, depth, seen):
    if depth > _MAX_DEPTH:
        raise Unhashable("value nested too deeply")
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return {"int": str(int(value))}
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return {"float": "nan" if math.isnan(f) else repr(f)}
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            return {"objarray": [_canon(v, depth + 1, seen) for v in value.ravel().tolist()],
                    "shape": list(value.shape)}
        arr = np.ascontiguousarray(value)
        return {"ndarray": hashlib.sha256(arr.tobytes()).hexdigest(), "dtype": arr.dtype.str,
                "shape": list(arr.shape)}
    if isinstance(value, (list, tuple)):
        return {type(value).__name__: [_canon(v, depth + 1, seen) for v in value]}
    if isinstance(value, (set, frozenset)):
        return {"set": sorted(json.dumps(_canon(v, depth + 1, seen), sort_keys=True) for v in value)}
    if isinstance(value, dict):
        items = [(json.dumps(_canon(k, depth + 1, seen), sort_keys=True), _canon(v, depth + 1, seen))
                 for k, v in value.items()]
        return {"dict": sorted(items, key=lambda kv: kv[0])}
    if isinstance(value, (type, types.FunctionType, types.BuiltinFunctionType, types.MethodType)):
        if isinstance(value, types.MethodType):
            return {"method": _canon(value.__self__, depth + 1, seen), "func": callable_identity(value.__func__)}
        return {"callable": callable_identity(value)}
    custom = getattr(type(value), "__arlo_hash__", None)
    if custom is not None:
        return {"custom": callable_identity(type(value))[0], "value": _canon(custom(value), depth + 1, seen)}
    if id(value) in seen:
        return {"cycle": type(value).__qualname__}
    seen = seen | {id(value)}
    if hasattr(value, "get_params") and hasattr(value, "fit"):  # scikit-learn style estimator
        fitted = {k: v for k, v in vars(value).items() if k.endswith("_") and not k.startswith("_")}
        return {"estimator": callable_identity(type(value)), "params": _canon(value.get_params(), depth + 1, seen),
                "fitted": _canon(fitted, depth + 1, seen)}
    if isinstance(value, types.ModuleType):
        return {"module": value.__name__}
    state = getattr(value, "__dict__", None)
    if state is None:
        slots = getattr(type(value), "__slots__", None)
        if slots:
            state = {s: getattr(value, s) for s in slots if hasattr(value, s)}
        else:
            raise Unhashable(f"cannot hash a {type(value).__qualname__}")
    return {"object": callable_identity(type(value)), "state": _canon(state, depth + 1, seen)}


def hash_value(value):
    """The sha256 hex digest of ``value``'s canonical form.

    Raises:
        Unhashable: when part of the value has no stable hash.
    """
    try:
        canon = _canon(value, 0, frozenset())
    except RecursionError as exc:  # pragma: no cover
        raise Unhashable("value nested too deeply") from exc
    return hashlib.sha256(json.dumps(canon, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def stage_key(identity, params, upstream_keys, env_fingerprint, seed):
    """The cache key of one stage run (DESIGN.md): sha256 of all that determines its output."""
    return hash_value({"stage": identity, "params": params, "upstream": list(upstream_keys),
                       "env": env_fingerprint, "seed": seed})
