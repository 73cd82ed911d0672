"""Values of hyper-parameters: how two are compared (:func:`same_value`) and their JSON forms
(:func:`to_json_value`, :func:`from_json_value`; see :meth:`arlo_dag.HyperParameter.to_dict` for what
round-trips)."""

import importlib
import math
from typing import Any

import numpy as np

__all__ = ["same_value", "hash_part", "to_json_value", "from_json_value", "NotJsonable", "PLAIN_TYPES", "is_number"]

#: Values Optuna takes as categorical choices, and that hash as themselves in a definition.
PLAIN_TYPES = (type(None), bool, int, float, str)


def is_number(v: object) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and np.isfinite(v)


def same_value(a: Any, b: Any) -> bool:
    """``a`` and ``b`` are the same value: the same object, or of the same type and equal (lists and
    tuples element by element; values whose ``==`` fails or is not a bool, such as arrays, only when
    they are the same object)."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_value(a[k], b[k]) for k in a)
    if isinstance(a, float) and math.isnan(a) and math.isnan(b):
        return True
    try:
        eq = a == b
    except Exception:  # noqa: BLE001 - an object whose == fails: identity only
        return False
    return eq if isinstance(eq, bool) else False


def hash_part(value: Any) -> Any:
    """A hashable stand-in of a definition field (lists by length and their plain elements)."""
    if isinstance(value, list):
        return ("list", len(value), tuple(v for v in value if isinstance(v, PLAIN_TYPES)))
    return value if isinstance(value, PLAIN_TYPES) else type(value).__name__


class NotJsonable(Exception):
    """A value with no JSON form (the message says which and why)."""


_TAGS = ("__import__", "__tuple__", "__float__", "__dict__")


def to_json_value(value: Any) -> Any:
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else {"__float__": repr(f)}
    if isinstance(value, list):
        return [to_json_value(v) for v in value]
    if isinstance(value, tuple) and type(value) is tuple:
        return {"__tuple__": [to_json_value(v) for v in value]}
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise NotJsonable(f"a dict with keys that are not str ({value!r:.60})")
        out = {k: to_json_value(v) for k, v in value.items()}
        return {"__dict__": out} if len(out) == 1 and next(iter(out)) in _TAGS else out
    if isinstance(value, type) or callable(value) and hasattr(value, "__qualname__") and hasattr(value, "__module__"):
        return {"__import__": _import_path(value)}
    raise NotJsonable(f"{value!r:.60} is a {type(value).__qualname__} object")


def _import_path(obj) -> str:
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if not module or not qualname or "<" in qualname or module == "__main__":
        raise NotJsonable(f"{obj!r:.60} cannot be imported by name (module {module!r}, name {qualname!r})")
    try:
        found = _import_object(module, qualname)
    except NotJsonable:
        found = None
    if found is not obj:
        raise NotJsonable(f"{obj!r:.60} is not what {module}:{qualname} imports")
    return f"{module}:{qualname}"


def _import_object(module, qualname):
    try:
        found = importlib.import_module(module)
        for part in qualname.split("."):
            found = getattr(found, part)
    except (ImportError, AttributeError) as exc:
        raise NotJsonable(f"cannot import {module}:{qualname} ({exc})") from None
    return found


def from_json_value(value: Any) -> Any:
    if isinstance(value, list):
        return [from_json_value(v) for v in value]
    if isinstance(value, dict):
        if len(value) == 1:
            (tag, inner), = value.items()
            if tag == "__import__":
                return _import_object(*inner.split(":", 1))
            if tag == "__tuple__":
                return tuple(from_json_value(v) for v in inner)
            if tag == "__float__":
                return float(inner)
            if tag == "__dict__":
                return {k: from_json_value(v) for k, v in inner.items()}
        return {k: from_json_value(v) for k, v in value.items()}
    return value
