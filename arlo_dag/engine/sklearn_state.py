"""A scikit-learn estimator's state as plain JSON and arrays: read back without running code, and without
importing ``skops`` (whose import walks every scikit-learn estimator: about a second per process).

An estimator is written as ``{"sk": "<module>:<class>", "state": <its __getstate__()>}`` where the state's
values are JSON values, tuples, dicts with string keys, NumPy scalars and dtypes, arrays (handed to the
caller, who stores them in the entry's ``.npz``) and nested estimators (a forest's trees, its template
estimator).  Anything else (a ``RandomState``, a callable, a user class) raises :class:`NotPlain`, and the
caller writes the estimator otherwise (``skops``, with its trusted-type list).

Reading rebuilds only classes of ``sklearn.*`` modules that are :class:`sklearn.base.BaseEstimator`
subclasses, through ``cls.__new__`` and scikit-learn's own ``__setstate__`` (what unpickling does for an
estimator, minus the code a pickle could name).  A tree's ``Tree`` object is not part of this: the caller
writes it as arrays (see :mod:`arlo_dag.engine.safe_leaves`).
"""

import importlib
import json
from collections.abc import Callable
from typing import Any

__all__ = ["NotPlain", "encode", "decode"]


class NotPlain(Exception):
    """A value of the estimator's state that has no plain form here."""


def encode(est: Any, add_array: Callable[[Any], str]) -> str:
    """The JSON text of estimator ``est``; ``add_array(array) -> name`` stores each array.

    Raises:
        NotPlain: a value of its state (or of a nested estimator's) has no plain form.
    """
    return json.dumps(_node(est, add_array), separators=(",", ":"))


def decode(text: str, get_array: Callable[[str], Any]) -> Any:
    """The estimator of :func:`encode`'s ``text``; ``get_array(name)`` gives each stored array.

    Raises:
        ValueError: the text names a class outside ``sklearn.*`` estimators, or is malformed.
    """
    return _value(json.loads(text), get_array)


def _node(value: Any, add_array: Callable[[Any], str]) -> Any:
    """``value`` as JSON-able nodes (arrays stored with ``add_array``).

    Raises:
        NotPlain: a value with no plain form.
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if type(value) in (int, float):
        return value
    if isinstance(value, list):
        return [_node(v, add_array) for v in value]
    if type(value) is tuple:
        return {"t": [_node(v, add_array) for v in value]}
    if type(value) is dict:
        if not all(type(k) is str for k in value):
            raise NotPlain("a dict whose keys are not all str")
        return {"d": {k: _node(v, add_array) for k, v in value.items()}}
    cls = type(value)
    module = cls.__module__
    if module == "numpy":
        import numpy as np

        if cls is np.ndarray:
            if value.dtype.hasobject:
                raise NotPlain("an array of objects")
            return {"a": add_array(value)}
        if isinstance(value, np.generic) and not value.dtype.hasobject and value.dtype.kind in "biufc":
            return {"n": value.dtype.str, "v": _node(value.item(), add_array)} if value.dtype.kind != "c" else \
                {"n": value.dtype.str, "c": [value.real.item(), value.imag.item()]}
        if isinstance(value, np.dtype) and not value.hasobject and value.fields is None:
            return {"dt": value.str}
        raise NotPlain(f"a numpy {cls.__name__}")
    if module.startswith("sklearn.") and hasattr(value, "get_params") and hasattr(value, "__getstate__"):
        state = value.__getstate__()
        if type(state) is not dict:
            raise NotPlain(f"{cls.__qualname__}'s state is not a dict")
        return {"sk": f"{module}:{cls.__qualname__}", "state": _node(state, add_array)["d"]}
    raise NotPlain(f"a {module}.{cls.__qualname__}")


def _value(node: Any, get_array: Callable[[str], Any]) -> Any:
    """The value of a node of :func:`_node` (arrays from ``get_array``).

    Raises:
        ValueError: a malformed node, or one naming a dtype or class that is not allowed.
    """
    if node is None or isinstance(node, (bool, str, int, float)):
        return node
    if isinstance(node, list):
        return [_value(v, get_array) for v in node]
    if not isinstance(node, dict) or len(node) not in (1, 2):
        raise ValueError("malformed estimator state")
    if "t" in node:
        return tuple(_value(v, get_array) for v in node["t"])
    if "d" in node:
        return {str(k): _value(v, get_array) for k, v in node["d"].items()}
    if "a" in node:
        return get_array(node["a"])
    if "n" in node:
        import numpy as np

        dtype = np.dtype(node["n"])
        if dtype.kind not in "biufc":
            raise ValueError(f"a scalar of dtype {node['n']!r:.20}")
        scalar: Any = complex(*node["c"]) if "c" in node else node["v"]
        return dtype.type(scalar)
    if "dt" in node:
        import numpy as np

        dtype = np.dtype(node["dt"])
        if dtype.hasobject:
            raise ValueError("an object dtype")
        return dtype
    if "sk" in node:
        return _estimator(node["sk"], {str(k): _value(v, get_array) for k, v in node["state"].items()})
    raise ValueError("malformed estimator state")


def _estimator(name: str, state: dict[str, Any]) -> Any:
    """The scikit-learn estimator ``'module:qualname'`` ``name`` with ``state`` set.

    Raises:
        ValueError: a name outside scikit-learn's estimators.
    """
    from sklearn.base import BaseEstimator

    module, _, qualname = str(name).partition(":")
    if not module.startswith("sklearn.") or not qualname.isidentifier():
        raise ValueError(f"a class outside scikit-learn's estimators: {name!r:.80}")
    cls = getattr(importlib.import_module(module), qualname, None)
    if not (isinstance(cls, type) and issubclass(cls, BaseEstimator)):
        raise ValueError(f"not a scikit-learn estimator: {name!r:.80}")
    maker: Any = cls  # a scikit-learn estimator class (read as Any)
    est = maker.__new__(maker)
    est.__setstate__(state)
    return est
