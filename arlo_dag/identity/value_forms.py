"""How values look to the hasher: a :func:`functools.singledispatch` registry of canonical forms.

Each handler turns a value into plain JSON-able data; containers hand their elements back to the
walk (``walk.canon``), code goes to ``walk.code`` (see :mod:`arlo_dag.identity.code_walk`).  Users teach the
hasher their own types with :func:`register_hasher`.  A value no handler knows is hashed by
``walk.generic``: a pure-Python object by its class and state, anything else is :class:`Unhashable`.
"""

import functools
import hashlib
import json
import logging
import math
import pathlib
import re
import struct
import sys
import threading
import types
from collections.abc import Callable
from typing import Any, TypeAlias, TypeVar, overload

import numpy as np

from arlo_dag.core.session import current_session
from arlo_dag.identity.code_identity import MemoDict
from arlo_dag.identity.code_identity import code_digest as _code_digest
from arlo_dag.identity.code_nodes import Form, WalkLike

__all__ = ["Unhashable", "register_hasher", "canonical", "instance_state", "is_pure_python", "register_lazy_types",
           "sort_key", "LAZY_LIBRARIES"]


class Unhashable(Exception):
    """A value has no stable content hash (the message says which part and why)."""


#: A handler of :func:`canonical`: ``handler(value, walk) -> form``.
Handler: TypeAlias = Callable[[Any, WalkLike], Form]
_F = TypeVar("_F", bound=Callable[..., Any])


# -- the registry -----------------------------------------------------------------------------------------
@functools.singledispatch
def canonical(value: object, walk: WalkLike) -> Form:
    """The canonical form of ``value`` (dispatched on its type).

    Args:
        value: any value.
        walk (WalkLike): the walk the form is built in (containers hand their elements back to it).

    Raises:
        Unhashable: when part of the value has no stable hash.
    """
    return walk.generic(value)


@overload
def register_hasher(cls: type, fn: None = None) -> Callable[[_F], _F]: ...


@overload
def register_hasher(cls: type, fn: _F) -> _F: ...


def register_hasher(cls: type, fn: _F | None = None) -> _F | Callable[[_F], _F]:
    """Teach the hasher a type: ``fn(value)`` returns plain data (hashed in turn) that identifies it.

    Args:
        cls (type): the type (subclasses too).
        fn (callable, None): ``fn(value) -> data``; without it, use as a decorator.

    Returns:
        callable: ``fn`` (or, without it, a decorator that registers the function it decorates).

    Example::

        @register_hasher(MyGrid)
        def _(grid):
            return {"cells": grid.cells_array(), "size": grid.size}
    """
    if fn is None:
        def decorate(f: _F) -> _F:
            return register_hasher(cls, f)

        return decorate
    registered = fn

    def canon(value: object, walk: WalkLike) -> Form:
        return {"registered": walk.code(type(value)), "value": walk.canon(registered(value))}

    canonical.register(cls)(canon)
    return fn


def _register(cls: type) -> Callable[[Handler], Handler]:
    """A decorator that registers a handler of :func:`canonical` for ``cls`` (and its subclasses)."""
    return canonical.register(cls)


def sort_key(form: Form) -> str:
    """A stable order for canonical forms (set elements, dict keys): their JSON, code by name.

    Args:
        form: a canonical form.
    """
    return json.dumps(form, sort_keys=True, default=lambda ref: {"ref": ref.name})


@_register(type(Ellipsis))
@_register(type(NotImplemented))
def _(value: Any, walk: WalkLike) -> Form:
    return {"const": repr(value)}


@_register(type(None))
@_register(bool)
@_register(str)
def _(value: Any, walk: WalkLike) -> Form:
    return value


@_register(np.bool_)
def _(value: Any, walk: WalkLike) -> Form:
    return {"np.bool": bool(value)}


@_register(int)
@_register(np.integer)
def _(value: Any, walk: WalkLike) -> Form:
    return {"int": str(int(value))}


@_register(float)
@_register(np.floating)
def _(value: Any, walk: WalkLike) -> Form:
    f = float(value)
    return {"float": "nan" if math.isnan(f) else repr(f), "t": type(value).__name__}


@_register(complex)
@_register(np.complexfloating)
def _(value: Any, walk: WalkLike) -> Form:
    return {"complex": repr(complex(value))}


@_register(bytes)
@_register(bytearray)
def _(value: Any, walk: WalkLike) -> Form:
    return {type(value).__name__: hashlib.sha256(bytes(value)).hexdigest()}


@_register(np.ndarray)
def _(value: Any, walk: WalkLike) -> Form:
    if value.dtype == object:
        return {"objarray": [walk.canon(v) for v in value.ravel().tolist()], "shape": list(value.shape)}
    arr = np.ascontiguousarray(value)
    return {"ndarray": hashlib.sha256(arr.tobytes()).hexdigest(), "dtype": arr.dtype.str, "shape": list(arr.shape)}


@_register(np.dtype)
def _(value: Any, walk: WalkLike) -> Form:
    return {"dtype": value.str}


@_register(pathlib.PurePath)
def _(value: Any, walk: WalkLike) -> Form:  # by the path it names: its lazily filled caches (_str, _hash, parts) are not state
    return {"path": str(value), "t": type(value).__name__}


@_register(list)
@_register(tuple)
def _(value: Any, walk: WalkLike) -> Form:
    body = [walk.canon(v) for v in value]
    if type(value) not in (list, tuple):  # a namedtuple or list subclass: its class matters too
        return {"seq": walk.code(type(value)), "items": body, "state": walk.canon(instance_state(value))}
    return {type(value).__name__: body}


@_register(set)
@_register(frozenset)
def _(value: Any, walk: WalkLike) -> Form:
    return {"set": sorted((walk.canon(v) for v in value), key=sort_key)}


class StateDict(dict[str, Any]):
    """An object's attributes (what :func:`instance_state` returns): hashed in sorted order, since the
    order in which attributes were set does not change what the object does."""


@_register(StateDict)
def _(value: Any, walk: WalkLike) -> Form:
    keyed = sorted(((walk.canon(k), k) for k in value), key=lambda kv: sort_key(kv[0]))
    return {"state": [[ck, walk.canon(value[k])] for ck, k in keyed]}


@_register(dict)
def _(value: Any, walk: WalkLike) -> Form:
    """Dicts in insertion order: a stage that iterates one (``list(d)[0]``, a sum of floats in order)
    gives what that order gives."""
    if isinstance(value, MemoDict):
        return {"memo": walk.code(type(value))}
    body = [[walk.canon(k), walk.canon(v)] for k, v in value.items()]
    if type(value) is not dict:  # OrderedDict, defaultdict, user subclasses
        extra = {"default_factory": value.default_factory} if hasattr(value, "default_factory") else {}
        return {"mapping": walk.code(type(value)), "items": body, "extra": walk.canon(extra)}
    return {"dict": body}


@_register(types.MappingProxyType)
def _(value: Any, walk: WalkLike) -> Form:
    return {"mappingproxy": walk.canon(dict(value))}


@_register(types.ModuleType)
def _(value: Any, walk: WalkLike) -> Form:
    return walk.module(value, frozenset())


@_register(functools.partial)
def _(value: Any, walk: WalkLike) -> Form:
    return {"partial": walk.canon(value.func), "args": walk.canon(list(value.args)),
            "keywords": walk.canon(dict(value.keywords)), "state": walk.canon(dict(getattr(value, "__dict__", {})))}


@_register(types.CodeType)
def _(value: Any, walk: WalkLike) -> Form:
    return {"code_object": _code_digest(value)}


@_register(np.random.Generator)
def _(value: Any, walk: WalkLike) -> Form:
    return {"generator": walk.canon(value.bit_generator.state)}


@_register(np.random.RandomState)
def _(value: Any, walk: WalkLike) -> Form:
    return {"random_state": walk.canon(value.get_state(legacy=False))}


@_register(re.Pattern)
def _(value: Any, walk: WalkLike) -> Form:
    return {"regex": value.pattern if isinstance(value.pattern, str) else repr(value.pattern), "flags": value.flags}


@_register(range)
@_register(slice)
def _(value: Any, walk: WalkLike) -> Form:
    return {type(value).__name__: [walk.canon(value.start), walk.canon(value.stop), walk.canon(value.step)]}


@_register(functools.cached_property)
def _(value: Any, walk: WalkLike) -> Form:
    return {"cached_property": walk.canon(value.func), "name": value.attrname}


@_register(logging.Logger)
@_register(logging.LoggerAdapter)
def _(value: Any, walk: WalkLike) -> Form:
    """A logger by its name: what it writes never changes a result (its handlers hold locks)."""
    logger = value.logger if isinstance(value, logging.LoggerAdapter) else value
    return {"logger": logger.name}


@_register(type(threading.Lock()))
@_register(type(threading.RLock()))
def _(value: Any, walk: WalkLike) -> Form:
    """A lock by its kind: whether it is held at the moment never changes a result."""
    return {"lock": type(value).__name__}


@_register(np.ma.MaskedArray)
def _(value: Any, walk: WalkLike) -> Form:
    return {"masked": walk.canon(np.ma.getdata(value)), "mask": walk.canon(np.ma.getmaskarray(value)),
            "fill_value": walk.canon(value.fill_value), "class": walk.code(type(value))}


def _own_slots(cls: type) -> list[str]:
    """The slot names ``cls`` itself declares (``__slots__``, a str or a sequence), less ``__dict__`` and
    ``__weakref__``."""
    slots = cls.__dict__.get("__slots__", ())
    return [s for s in ([slots] if isinstance(slots, str) else slots) if s not in ("__dict__", "__weakref__")]


def _cached_names(cls: type) -> frozenset[str]:
    """The names under which ``cls``'s ``functools.cached_property`` members cache their values."""
    found: frozenset[str] | None = _CACHED.get(cls)
    if found is None:
        found = frozenset(v.attrname for base in cls.__mro__ for v in base.__dict__.values()
                          if isinstance(v, functools.cached_property) and v.attrname)
        _CACHED[cls] = found
    return found


_CACHED = current_session().memo("identity.value_forms.cached")


def instance_state(value: object) -> StateDict:
    """An object's attributes and slots, without the values ``functools.cached_property`` cached (they are
    derived from the rest), as a :class:`StateDict` (slots under ``'slot:NAME'``).

    Args:
        value: any object (one without attributes gives an empty StateDict).
    """
    state = StateDict(getattr(value, "__dict__", {}) or {})
    for name in _cached_names(type(value)):
        state.pop(name, None)
    for cls in type(value).__mro__:
        for s in _own_slots(cls):
            if hasattr(value, s):
                state[f"slot:{s}"] = getattr(value, s)
    return state


def is_pure_python(cls: type) -> bool:
    """True when instances keep all their state in ``__dict__`` and ``__slots__`` (no C fields).

    The instance layout tells: a class made only of Python classes is as big as ``object`` plus one
    pointer per slot, plus its ``__dict__`` and ``__weakref__`` pointers; a C base (a lock, a
    tensor, an exception) makes it bigger.

    Args:
        cls (type): the class (the answer is remembered per class).
    """
    found: bool | None = _PURE.get(cls)
    if found is None:
        n_slots = sum(len(_own_slots(base)) for base in cls.__mro__)
        found = cls.__itemsize__ == 0 and cls.__basicsize__ <= object.__basicsize__ + _PTR * (n_slots + 2)
        _PURE[cls] = found
    return found


_PURE = current_session().memo("identity.value_forms.pure")
_PTR = struct.calcsize("P")


LAZY_LIBRARIES = ("torch", "pandas")
_LAZY_DONE = current_session().memo("identity.value_forms.lazy_done", kind="state")  # library -> True once registered


def register_lazy_types() -> None:
    """Handlers for libraries that are imported only if the user imported them (torch, pandas).

    Each library's handlers are registered once, the first time this is called after it was imported.
    """
    pd = sys.modules.get("pandas")
    if pd is not None and not _LAZY_DONE.get("pandas"):
        _LAZY_DONE["pandas"] = True

        @_register(pd.DataFrame)
        @_register(pd.Series)
        @_register(pd.Index)
        def _(value: Any, walk: WalkLike) -> Form:
            rows = pd.util.hash_pandas_object(value, index=not isinstance(value, pd.Index)).to_numpy()
            extra = {"columns": walk.canon([str(c) for c in value.columns]),
                     "dtypes": [str(d) for d in value.dtypes]} if isinstance(value, pd.DataFrame) else {
                "dtype": str(value.dtype), "name": walk.canon(getattr(value, "name", None))}
            return {"pandas": type(value).__name__, "rows": hashlib.sha256(rows.tobytes()).hexdigest(),
                    "shape": list(value.shape), **extra}

    torch = sys.modules.get("torch")
    if torch is not None and not _LAZY_DONE.get("torch"):
        _LAZY_DONE["torch"] = True

        @_register(torch.Tensor)
        def _(value: Any, walk: WalkLike) -> Form:
            t = value.detach().cpu().contiguous()
            try:
                data = t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.view(torch.int16).numpy().tobytes()
            except (TypeError, RuntimeError) as exc:
                raise Unhashable(f"cannot hash a torch tensor of dtype {t.dtype}: {exc}") from None
            return {"tensor": hashlib.sha256(data).hexdigest(), "dtype": str(t.dtype), "shape": list(t.shape),
                    "class": walk.code(type(value)), "requires_grad": bool(value.requires_grad)}

        @_register(torch.dtype)
        @_register(torch.device)
        def _(value: Any, walk: WalkLike) -> Form:
            return {"torch": str(value)}
