"""Content hashing for cache keys (DESIGN.md "Cache key").

:func:`hash_value` gives a stable sha256 of a value built from what it *is* — never from its pickle
bytes, never from ``hash()`` or ``id()`` — so that two processes (any ``PYTHONHASHSEED``) agree:

- JSON scalars, lists, tuples, dicts (keys sorted), sets (elements sorted): canonically;
- numpy arrays and scalars, torch tensors: dtype, shape and bytes; numpy generators: their state;
- **code** (functions, lambdas, closures, classes, bound methods): by what it does and everything it
  reaches, found through the code objects themselves (see :mod:`arlo_dag.code_identity`): the
  bytecode and constants, default values, closure cells, and every global, attribute or imported
  module it reads — recursively through project and user code (helpers, base classes, methods,
  module-level constants), while library code is identified by its distribution and version.  Code
  with no source file (a notebook, ``python -c``, ``exec``) is covered the same way;
- ``functools.partial``: function, arguments and keywords;
- objects that define ``__arlo_hash__()``: their class plus what it returns (EnvSpec, datasets,
  metrics, blocks);
- other objects of pure-Python classes (dataclasses, ``__slots__``, scikit-learn estimators,
  ``nn.Module``): their class plus their whole state;
- types registered with :func:`register_hasher` (a :func:`functools.singledispatch` registry).

Anything else — an object whose state lives in C (a lock, an open file, a C-extension object) — is
:class:`Unhashable`: the engine then runs the stage without caching it and says why.  Nothing is
ever guessed from a partial ``__dict__``.

A module-level memo (a cache whose contents never change a result) is a :class:`MemoDict`, which
the hasher skips.
"""

import builtins
import functools
import hashlib
import json
import math
import re
import struct
import sys
import types

import numpy as np

from .code_identity import MemoDict, code_references, is_library_file, library_of, runtime_identity
from .code_identity import code_digest as _code_digest

__all__ = ["hash_value", "stage_key", "stage_key_parts", "KeyBuilder", "Unhashable", "register_hasher",
           "MemoDict", "code_fingerprint"]

_MAX_DEPTH = 200
_SKIPPED_CLASS_MEMBERS = frozenset({"__dict__", "__weakref__", "__module__", "__qualname__", "__doc__", "_abc_impl",
                                    "__parameters__", "__orig_bases__", "__annotations__", "__firstlineno__",
                                    "__static_attributes__", "__slotnames__"})


class Unhashable(Exception):
    """A value has no stable content hash (the message says which part and why)."""


# -- the registry -----------------------------------------------------------------------------------------
@functools.singledispatch
def _canonical(value, walk):
    return walk.generic(value)


def register_hasher(cls, fn=None):
    """Teach the hasher a type: ``fn(value)`` returns plain data (hashed in turn) that identifies it.

    Args:
        cls (type): the type (subclasses too).
        fn (callable, None): ``fn(value) -> data``; without it, use as a decorator.

    Returns:
        callable: ``fn``.

    Example::

        @register_hasher(MyGrid)
        def _(grid):
            return {"cells": grid.cells_array(), "size": grid.size}
    """
    if fn is None:
        return lambda f: register_hasher(cls, f)

    def canon(value, walk):
        return {"registered": walk.code(type(value)), "value": walk.canon(fn(value))}

    _canonical.register(cls)(canon)
    return fn


def _register(cls):
    return _canonical.register(cls)


@_register(type(Ellipsis))
@_register(type(NotImplemented))
def _(value, walk):
    return {"const": repr(value)}


@_register(type(None))
@_register(bool)
@_register(str)
def _(value, walk):
    return value


@_register(np.bool_)
def _(value, walk):
    return {"np.bool": bool(value)}


@_register(int)
@_register(np.integer)
def _(value, walk):
    return {"int": str(int(value))}


@_register(float)
@_register(np.floating)
def _(value, walk):
    f = float(value)
    return {"float": "nan" if math.isnan(f) else repr(f), "t": type(value).__name__}


@_register(complex)
@_register(np.complexfloating)
def _(value, walk):
    return {"complex": repr(complex(value))}


@_register(bytes)
@_register(bytearray)
def _(value, walk):
    return {type(value).__name__: hashlib.sha256(bytes(value)).hexdigest()}


@_register(np.ndarray)
def _(value, walk):
    if value.dtype == object:
        return {"objarray": [walk.canon(v) for v in value.ravel().tolist()], "shape": list(value.shape)}
    arr = np.ascontiguousarray(value)
    return {"ndarray": hashlib.sha256(arr.tobytes()).hexdigest(), "dtype": arr.dtype.str, "shape": list(arr.shape)}


@_register(np.dtype)
def _(value, walk):
    return {"dtype": value.str}


@_register(list)
@_register(tuple)
def _(value, walk):
    body = [walk.canon(v) for v in value]
    if type(value) not in (list, tuple):  # a namedtuple or list subclass: its class matters too
        return {"seq": walk.code(type(value)), "items": body, "state": walk.canon(_instance_state(value))}
    return {type(value).__name__: body}


@_register(set)
@_register(frozenset)
def _(value, walk):
    items = sorted(json.dumps(walk.canon(v), sort_keys=True) for v in value)
    return {"set": items}


@_register(dict)
def _(value, walk):
    if isinstance(value, MemoDict):
        return {"memo": walk.code(type(value))}
    keyed = sorted(((json.dumps(walk.canon(k), sort_keys=True), k) for k in value), key=lambda kv: kv[0])
    body = [[ck, walk.canon(value[k])] for ck, k in keyed]
    if type(value) is not dict:  # OrderedDict, defaultdict, user subclasses
        extra = {"default_factory": value.default_factory} if hasattr(value, "default_factory") else {}
        return {"mapping": walk.code(type(value)), "items": body, "extra": walk.canon(extra)}
    return {"dict": body}


@_register(types.MappingProxyType)
def _(value, walk):
    return {"mappingproxy": walk.canon(dict(value))}


@_register(types.ModuleType)
def _(value, walk):
    return walk.module(value, frozenset())


@_register(functools.partial)
def _(value, walk):
    return {"partial": walk.canon(value.func), "args": walk.canon(list(value.args)),
            "keywords": walk.canon(dict(value.keywords)), "state": walk.canon(dict(getattr(value, "__dict__", {})))}


@_register(types.CodeType)
def _(value, walk):
    return {"code_object": _code_digest(value)}


@_register(np.random.Generator)
def _(value, walk):
    return {"generator": walk.canon(value.bit_generator.state)}


@_register(np.random.RandomState)
def _(value, walk):
    return {"random_state": walk.canon(value.get_state(legacy=False))}


@_register(re.Pattern)
def _(value, walk):
    return {"regex": value.pattern if isinstance(value.pattern, str) else repr(value.pattern), "flags": value.flags}


@_register(range)
@_register(slice)
def _(value, walk):
    return {type(value).__name__: [walk.canon(value.start), walk.canon(value.stop), walk.canon(value.step)]}


def _instance_state(value):
    state = dict(getattr(value, "__dict__", {}) or {})
    for cls in type(value).__mro__:
        slots = cls.__dict__.get("__slots__", ())
        for s in ([slots] if isinstance(slots, str) else slots):
            if s not in ("__dict__", "__weakref__") and hasattr(value, s):
                state[f"slot:{s}"] = getattr(value, s)
    return state


def _is_pure_python(cls):
    """True when instances keep all their state in ``__dict__`` and ``__slots__`` (no C fields).

    The instance layout tells: a class made only of Python classes is as big as ``object`` plus one
    pointer per slot, plus its ``__dict__`` and ``__weakref__`` pointers; a C base (a lock, a
    tensor, an exception) makes it bigger.
    """
    found = _PURE.get(cls)
    if found is None:
        n_slots = 0
        for base in cls.__mro__:
            slots = base.__dict__.get("__slots__", ())
            n_slots += sum(1 for s in ([slots] if isinstance(slots, str) else slots)
                           if s not in ("__dict__", "__weakref__"))
        found = cls.__itemsize__ == 0 and cls.__basicsize__ <= object.__basicsize__ + _PTR * (n_slots + 2)
        _PURE[cls] = found
    return found


_PURE = MemoDict()
_PTR = struct.calcsize("P")


def _register_lazy_types():
    """Handlers for libraries that are imported only if the user imported them (torch)."""
    torch = sys.modules.get("torch")
    if torch is not None and not getattr(_register_lazy_types, "torch_done", False):
        _register_lazy_types.torch_done = True

        @_register(torch.Tensor)
        def _(value, walk):
            t = value.detach().cpu().contiguous()
            try:
                data = t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.view(torch.int16).numpy().tobytes()
            except (TypeError, RuntimeError) as exc:
                raise Unhashable(f"cannot hash a torch tensor of dtype {t.dtype}: {exc}") from None
            return {"tensor": hashlib.sha256(data).hexdigest(), "dtype": str(t.dtype), "shape": list(t.shape),
                    "class": walk.code(type(value)), "requires_grad": bool(value.requires_grad)}

        @_register(torch.dtype)
        @_register(torch.device)
        def _(value, walk):
            return {"torch": str(value)}


# -- the walk ---------------------------------------------------------------------------------------------
_CODE_TYPES = (type, types.FunctionType, types.BuiltinFunctionType, types.MethodType, types.BuiltinMethodType,
               types.MethodWrapperType, types.WrapperDescriptorType, types.MethodDescriptorType,
               types.ClassMethodDescriptorType, staticmethod, classmethod, property, functools._lru_cache_wrapper,
               np.ufunc)

class _Walk:
    """One hashing pass: canonical forms of values, digests of the code they reach (cycles cut by name)."""

    def __init__(self, trace=False):
        self.depth = 0
        self.code_memo = {}  # id(obj) -> digest, for code objects seen in this pass
        self.in_progress = {}  # id(obj) -> name
        self.keep = []  # objects whose ids are memoised stay alive for the pass
        self.trace = {} if trace else None  # name -> {"digest", "calls"}: the user code reached
        self._calls = [[]]
        self.code_names = {}  # id(obj) -> its trace name
        self.code_libs = {}  # id(obj) -> the distribution of a library object
        self._libs = [set()]  # per code object being walked: the distributions it uses directly

    def canon(self, value):
        self.depth += 1
        try:
            if self.depth > _MAX_DEPTH:
                raise Unhashable("value nested too deeply")
            return _canonical(value, self)
        finally:
            self.depth -= 1

    # -- objects ----------------------------------------------------------------------------------------
    def generic(self, value):
        if type(value) in _CODE_TYPES or isinstance(value, _CODE_TYPES):
            return {"code": self.code(value)}
        cls = type(value)
        custom = getattr(cls, "__arlo_hash__", None)
        if custom is not None:
            return {"custom": self.code(cls), "value": self.canon(custom(value))}
        if cls.__module__ == "torch" or cls.__module__.startswith("torch."):
            _register_lazy_types()
            handler = _canonical.dispatch(cls)
            if handler is not _canonical.dispatch(object):
                return handler(value, self)
        if not _is_pure_python(cls):
            raise Unhashable(f"cannot hash a {cls.__module__}.{cls.__qualname__}: its state lives outside Python "
                             "(register a hasher for it with arlo_dag.hashing.register_hasher)")
        key = id(value)
        if key in self.in_progress:
            return {"cycle": self.in_progress[key]}
        self.in_progress[key] = f"{cls.__qualname__}#{len(self.in_progress)}"
        self.keep.append(value)
        try:
            return {"object": self.code(cls), "state": self.canon(_instance_state(value))}
        finally:
            del self.in_progress[key]

    # -- code -------------------------------------------------------------------------------------------
    def code(self, obj):
        """The digest of a function, class, method or other callable and all the code it reaches."""
        key = id(obj)
        memo = self.code_memo.get(key)
        if memo is not None:
            self._calls[-1].append(self.code_names[key])
            lib = self.code_libs.get(key)
            if lib is not None:
                self._libs[-1].add(lib)
            return memo
        if key in self.in_progress:
            return {"ref": self.in_progress[key]}
        name = _name_of(obj)
        self.in_progress[key] = name
        self.keep.append(obj)
        self._calls[-1].append(name)
        self._calls.append([])
        self._libs.append(set())
        try:
            form = self._code_form(obj)
        finally:
            del self.in_progress[key]
            calls = self._calls.pop()
            libs = self._libs.pop()
        digest = hashlib.sha256(json.dumps(form, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
        self.code_memo[key] = digest
        self.code_names[key] = name
        if self.trace is not None and "lib" not in form:
            self.trace[name] = {"digest": digest, "calls": sorted(set(calls)), "libs": sorted(libs)}
        elif "lib" in form:
            self.code_libs[key] = form["lib"]
            self._libs[-1].add(form["lib"])
        return digest

    def _code_form(self, obj):
        if isinstance(obj, type):
            return self._class_form(obj)
        if isinstance(obj, types.FunctionType):
            return self._function_form(obj)
        if isinstance(obj, types.MethodType):
            return {"method": self.canon(obj.__func__), "self": self.canon(obj.__self__)}
        if isinstance(obj, (staticmethod, classmethod)):
            return {type(obj).__name__: self.canon(obj.__func__)}
        if isinstance(obj, property):
            return {"property": [self.canon(f) for f in (obj.fget, obj.fset, obj.fdel)]}
        if isinstance(obj, functools._lru_cache_wrapper):
            return {"lru_cache": self.canon(obj.__wrapped__)}
        if isinstance(obj, np.ufunc):
            return {"ufunc": obj.__name__, "lib": library_of("numpy")}
        # a builtin function, bound builtin method, slot wrapper or method descriptor
        owner = getattr(obj, "__self__", None)
        objclass = getattr(obj, "__objclass__", None)
        name = getattr(obj, "__qualname__", None) or getattr(obj, "__name__", None)
        if name is None:
            raise Unhashable(f"cannot identify the callable {obj!r}")
        if owner is not None and not isinstance(owner, types.ModuleType):
            return {"builtin_method": name, "self": self.canon(owner)}
        module = getattr(obj, "__module__", None) or getattr(owner, "__name__", None) or getattr(
            objclass, "__module__", None) or "builtins"
        return {"builtin": f"{module}.{name}", "lib": library_of(module) or module}

    def _library_form(self, obj, module):
        """``{lib, name}`` when ``obj`` is library code, else None (then it is walked).

        Library code is code of a library module whose own code lives in library files: a class or
        function that ``exec`` or a notebook made under a library module's name is walked instead.
        """
        lib = library_of(module)
        if lib is None:
            return None
        if isinstance(obj, types.FunctionType):
            if not is_library_file(obj.__code__.co_filename):
                return None
        elif isinstance(obj, type):
            for member in obj.__dict__.values():
                fn = getattr(member, "__func__", member)
                code = getattr(fn, "__code__", None)
                if code is not None and not is_library_file(code.co_filename):
                    return None
            if module == "builtins" and getattr(builtins, obj.__qualname__, None) is not obj:
                return None
        return {"lib": lib, "name": f"{module}.{_qualname(obj)}"}

    def _class_form(self, cls):
        lib = self._library_form(cls, cls.__module__)
        if lib is not None:
            return lib
        members = {}
        for k in sorted(cls.__dict__):
            if k in _SKIPPED_CLASS_MEMBERS:
                continue
            v = cls.__dict__[k]
            if type(v).__name__ in ("member_descriptor", "getset_descriptor"):
                members[k] = {"slot": k}
                continue
            try:
                members[k] = self.canon(v)
            except Unhashable as exc:
                raise Unhashable(f"{_qualname(cls)}.{k}: {exc}") from None
        meta = type(cls)
        return {"class": f"{cls.__module__}.{_qualname(cls)}", "bases": [self.code(b) for b in cls.__bases__],
                "meta": None if meta is type else self.code(meta), "members": members}

    def _function_form(self, fn):
        module = fn.__globals__.get("__name__") if isinstance(fn.__globals__, dict) else None
        lib = self._library_form(fn, module) if module else None
        if lib is not None:
            return lib
        code = fn.__code__
        skip_doc = fn.__doc__ is not None and bool(code.co_consts) and code.co_consts[0] is fn.__doc__
        names, imports = code_references(code)
        form = {"function": _qualname(fn), "code": _code_digest(code, skip_doc)}
        if fn.__defaults__:
            form["defaults"] = self.canon(list(fn.__defaults__))
        if fn.__kwdefaults__:
            form["kwdefaults"] = self.canon(dict(fn.__kwdefaults__))
        if fn.__closure__:
            cells = []
            for var, cell in zip(code.co_freevars, fn.__closure__):
                try:
                    contents = cell.cell_contents
                except ValueError:  # an empty cell (a name assigned later)
                    cells.append([var, "<empty>"])
                    continue
                cells.append([var, self.canon(contents)])
            form["closure"] = cells
        glb = fn.__globals__
        reads = {}
        for name in sorted(names):
            if name in glb:
                value = glb[name]
                if name in ("__builtins__", "__name__", "__file__", "__spec__", "__loader__", "__package__",
                            "__cached__", "__doc__"):
                    continue
                try:
                    reads[name] = (self.module(value, names) if isinstance(value, types.ModuleType)
                                   else self.canon(value))
                except Unhashable as exc:
                    raise Unhashable(f"{_qualname(fn)} reads the module-level value {name!r}: {exc}") from None
        if reads:
            form["globals"] = reads
        if imports:
            form["imports"] = [self._import_form(mod, level, glb, names) for mod, level in imports]
        return form

    def _import_form(self, modname, level, glb, names):
        if level:
            package = glb.get("__package__") or ""
            try:
                import importlib.util

                modname = importlib.util.resolve_name("." * level + (modname or ""), package)
            except (ImportError, ValueError):
                return {"import": modname, "level": level, "unresolved": True}
        lib = library_of(modname)
        if lib is not None:
            self._libs[-1].add(lib)
            return {"import": modname, "lib": lib}
        mod = sys.modules.get(modname)
        if mod is None:
            import importlib

            try:
                mod = importlib.import_module(modname)
            except Exception as exc:  # noqa: BLE001 - the stage would fail the same way
                raise Unhashable(f"cannot import {modname!r} to hash it: {exc}") from None
        return {"import": modname, "module": self.module(mod, names)}

    def module(self, mod, names):
        """A module: libraries by distribution; user modules by the attributes the code reads of them."""
        lib = library_of(mod.__name__)
        if lib is not None:
            self._libs[-1].add(lib)
            return {"module": mod.__name__, "lib": lib}
        key = ("module", id(mod), names)
        if id(mod) in self.in_progress:
            return {"ref": mod.__name__}
        self.in_progress[id(mod)] = mod.__name__
        try:
            attrs = {}
            for name in sorted(names):
                if name in mod.__dict__ and not name.startswith("__"):
                    value = mod.__dict__[name]
                    attrs[name] = (self.module(value, names) if isinstance(value, types.ModuleType)
                                   else self.canon(value))
        finally:
            del self.in_progress[id(mod)]
        del key
        return {"module": mod.__name__, "attrs": attrs}


def _qualname(obj):
    return getattr(obj, "__qualname__", None) or getattr(obj, "__name__", None) or type(obj).__qualname__


def _name_of(obj):
    return f"{getattr(obj, '__module__', None) or '?'}.{_qualname(obj)}"


# -- public entry points ------------------------------------------------------------------------------------
def hash_value(value):
    """The sha256 hex digest of ``value``'s canonical form (see the module docstring).

    Raises:
        Unhashable: when part of the value has no stable hash; the message names it.
    """
    _register_lazy_types()
    try:
        canon = _Walk().canon(value)
    except RecursionError:
        raise Unhashable("value nested too deeply") from None
    return hashlib.sha256(json.dumps(canon, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def code_fingerprint(obj):
    """The digest of a function or class and every piece of code it reaches (see :func:`hash_value`).

    Raises:
        Unhashable: when some of that code reads a value that cannot be hashed.
    """
    _register_lazy_types()
    return _Walk().code(obj)


def _digest(canon):
    return hashlib.sha256(json.dumps(canon, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


class KeyBuilder:
    """Builds the keys of one plan's stages with one shared walk, so that the code the stages have
    in common (the engine, the dataset class, MushroomRL's glue...) is walked once per plan.

    The keys do not depend on the sharing: a stage's key is made of its own parts and its upstream
    key, and the walk is deterministic given those, so the same stage after the same upstream
    stages gets the same key in any plan and any process.
    """

    def __init__(self):
        _register_lazy_types()
        self._walk = _Walk(trace=True)

    def parts(self, identity, params, upstream_keys, env_fingerprint, seed):
        """``(key, parts)`` of one stage; see :func:`stage_key_parts`."""
        walk = self._walk
        try:
            code, trace, libraries = self._traced(walk, identity)
            param_digests, param_libraries = {}, {}
            for name in sorted(params):
                try:
                    param_digests[name], _, libs = self._traced(walk, params[name])
                except Unhashable as exc:
                    raise Unhashable(f"param {name!r}: {exc}") from None
                if libs:
                    param_libraries[name] = libs
        except RecursionError:
            raise Unhashable("value nested too deeply") from None
        parts = {"code": code, "params": param_digests, "upstream": list(upstream_keys), "env": env_fingerprint,
                 "seed": str(seed), "python": runtime_identity()}
        return _digest(parts), {**parts, "code_trace": {n: {"digest": e["digest"], "calls": e["calls"]}
                                                        for n, e in trace.items()},
                                "libraries": libraries, "param_libraries": param_libraries}

    @staticmethod
    def _traced(walk, value):
        """``(digest, user code reached, distributions used)`` of one value."""
        walk._calls[0], walk._libs[0] = [], set()
        digest = _digest(walk.canon(value))
        trace = _reachable(walk.trace, walk._calls[0])
        libraries = sorted(walk._libs[0].union(*(entry.get("libs", ()) for entry in trace.values())))
        return digest, trace, libraries


def _reachable(trace, roots):
    out, todo = {}, [r for r in roots if r]
    while todo:
        name = todo.pop()
        if name in out or name not in trace:
            continue
        out[name] = trace[name]
        todo.extend(trace[name]["calls"])
    return out


def stage_key_parts(identity, params, upstream_keys, env_fingerprint, seed):
    """The cache key of one stage run and the digests it is made of.

    Args:
        identity (dict): the stage function (hashed with all the code it reaches) under
            ``'function'``, its declared version and its block class's name.
        params (dict): the plain values the stage receives (settings that change only logging
            already removed).
        upstream_keys (list[str]), env_fingerprint (str, None), seed (int).

    Returns:
        tuple: ``(key, parts)``; ``parts`` holds one digest per component (``code``, each param,
        ``upstream``, ``env``, ``seed``, ``python``), ``code_trace`` (the user code the stage
        reaches, with its digests and what each calls: what ``--explain`` compares to say which code
        changed) and ``libraries`` (the distributions it uses, with their versions).

    Raises:
        Unhashable: when some part cannot be hashed (the message names it).
    """
    return KeyBuilder().parts(identity, params, upstream_keys, env_fingerprint, seed)


def stage_key(identity, params, upstream_keys, env_fingerprint, seed):
    """The cache key of one stage run (DESIGN.md): sha256 of all that determines its output.

    See :func:`stage_key_parts`.
    """
    return stage_key_parts(identity, params, upstream_keys, env_fingerprint, seed)[0]
