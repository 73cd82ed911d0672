"""How the walk forms each kind of code: a class, a function (its code object, globals, defaults,
closure), a library object (by name and distribution version), a module imported inside a function.

:class:`CodeForms` is mixed into :class:`~arlo_dag.identity.code_walk.Walk`, which supplies ``canon``,
``code``, ``_read`` and the walk's state; this module only builds forms."""

import builtins
import functools
import importlib
import importlib.util
import sys
import types

import numpy as np

from arlo_dag.identity.code_identity import _KIND as _LIBRARY_KINDS
from arlo_dag.identity.code_identity import code_digest as _code_digest
from arlo_dag.identity.code_identity import code_references, is_library_file, library_of
from arlo_dag.identity.code_memo import (
    ABSENT,
)
from arlo_dag.identity.value_forms import (
    Unhashable,
)

__all__ = ["CodeForms"]

_SKIPPED_CLASS_MEMBERS = frozenset({"__dict__", "__weakref__", "__module__", "__qualname__", "__doc__", "_abc_impl",
                                    "__parameters__", "__orig_bases__", "__annotations__", "__firstlineno__",
                                    "__static_attributes__", "__slotnames__"})
_DUNDER_GLOBALS = frozenset({"__builtins__", "__name__", "__file__", "__spec__", "__loader__", "__package__",
                             "__cached__", "__doc__"})


class CodeForms:
    """The form builders of a :class:`~arlo_dag.identity.code_walk.Walk` (one job: code -> form)."""

    def _code_form(self, obj, node):
        if isinstance(obj, type):
            return self._class_form(obj, node)
        if isinstance(obj, types.FunctionType):
            return self._function_form(obj, node)
        if isinstance(obj, types.MethodType):
            self._read(node, "attr", obj, "__self__", obj.__self__)
            return {"method": self.canon(obj.__func__), "self": self.canon(obj.__self__)}
        if isinstance(obj, (staticmethod, classmethod)):
            return {type(obj).__name__: self.canon(obj.__func__)}
        if isinstance(obj, property):
            return {"property": [self.canon(f) for f in (obj.fget, obj.fset, obj.fdel)]}
        if isinstance(obj, functools._lru_cache_wrapper):
            return {"lru_cache": self.canon(obj.__wrapped__)}
        if isinstance(obj, np.ufunc):
            lib = self._library(node, "numpy")
            node.libs.add(lib)
            return {"ufunc": obj.__name__, "lib": lib}
        owner = getattr(obj, "__self__", None)
        objclass = getattr(obj, "__objclass__", None)
        name = getattr(obj, "__qualname__", None) or getattr(obj, "__name__", None)
        if name is None:
            raise Unhashable(f"cannot identify the callable {obj!r}")
        if owner is not None and not isinstance(owner, types.ModuleType):
            self._read(node, "attr", obj, "__self__", owner)
            return {"builtin_method": name, "self": self.canon(owner)}
        module = getattr(obj, "__module__", None) or getattr(owner, "__name__", None) or getattr(
            objclass, "__module__", None) or "builtins"
        lib = self._library(node, module) or module
        node.libs.add(lib)
        return {"builtin": f"{module}.{name}", "lib": lib}

    def _library(self, node, modname):
        """:func:`library_of`, noted as a read (a test may stand in another version)."""
        lib = library_of(modname)
        if node is not None:
            node.reads.append(("item", _LIBRARY_KINDS, modname, lib))
        return lib

    def _library_form(self, obj, module, node=None):
        """``{lib, name}`` when ``obj`` is library code, else None (then it is walked).

        Library code is code of a library module whose own code lives in library files: a class or
        function that ``exec`` or a notebook made under a library module's name is walked instead.
        """
        lib = self._library(node, module)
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

    def _class_form(self, cls, node):
        lib = self._library_form(cls, cls.__module__, node)
        if lib is not None:
            node.libs.add(lib["lib"])
            return lib
        node.reads.append(("keys", cls, None, tuple(cls.__dict__)))
        self._read(node, "attr", cls, "__bases__", cls.__bases__)
        members = {}
        for k in sorted(cls.__dict__):
            if k in _SKIPPED_CLASS_MEMBERS:
                continue
            v = cls.__dict__[k]
            if type(v).__name__ in ("member_descriptor", "getset_descriptor"):
                members[k] = {"slot": k}
                continue
            self._read(node, "item", cls.__dict__, k, v)
            try:
                members[k] = self.canon(v)
            except Unhashable as exc:
                raise Unhashable(f"{_qualname(cls)}.{k}: {exc}") from None
        meta = type(cls)
        return {"class": f"{cls.__module__}.{_qualname(cls)}", "bases": [self.code(b) for b in cls.__bases__],
                "meta": None if meta is type else self.code(meta), "members": members}

    def _function_form(self, fn, node):
        glb = fn.__globals__
        module = glb.get("__name__") if isinstance(glb, dict) else None
        lib = self._library_form(fn, module, node) if module else None
        if lib is not None:
            node.libs.add(lib["lib"])
            return lib
        for attr in ("__code__", "__defaults__", "__kwdefaults__", "__closure__"):
            self._read(node, "attr", fn, attr, getattr(fn, attr))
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
                    self._read(node, "attr", cell, "cell_contents", ABSENT)
                    cells.append([var, "<empty>"])
                    continue
                self._read(node, "attr", cell, "cell_contents", contents)
                cells.append([var, self.canon(contents)])
            form["closure"] = cells
        reads = {}
        for name in sorted(names):
            if name in _DUNDER_GLOBALS:
                continue
            value = glb.get(name, ABSENT)
            self._read(node, "item", glb, name, value)
            if value is ABSENT:
                continue
            try:
                reads[name] = (self.module(value, names, node) if isinstance(value, types.ModuleType)
                               else self.canon(value))
            except Unhashable as exc:
                raise Unhashable(f"{_qualname(fn)} reads the module-level value {name!r}: {exc}") from None
        if reads:
            form["globals"] = reads
        if imports:
            form["imports"] = [self._import_form(mod, level, glb, names, node) for mod, level in imports]
        return form

    def _import_form(self, modname, level, glb, names, node):
        if level:
            try:
                modname = importlib.util.resolve_name("." * level + (modname or ""), glb.get("__package__") or "")
            except (ImportError, ValueError):
                return {"import": modname, "level": level, "unresolved": True}
        lib = self._library(node, modname)
        if lib is not None:
            node.libs.add(lib)
            return {"import": modname, "lib": lib}
        mod = sys.modules.get(modname)
        self._read(node, "item", sys.modules, modname, mod if mod is not None else ABSENT)
        if mod is None:
            try:
                mod = importlib.import_module(modname)
            except Exception as exc:  # noqa: BLE001 - the stage would fail the same way
                raise Unhashable(f"cannot import {modname!r} to hash it: {exc}") from None
        return {"import": modname, "module": self.module(mod, names, node)}

    def module(self, mod, names, node=None, seen=()):
        """A module: libraries by distribution; user modules by the attributes the code reads of them
        (``names``: every name the code reads, so ``pkg.sub.helper`` is followed through ``sub``)."""
        lib = self._library(node, mod.__name__)
        if lib is not None:
            if node is not None:
                node.libs.add(lib)
            return {"module": mod.__name__, "lib": lib}
        if mod.__name__ in seen:
            return {"module": mod.__name__, "seen": True}
        seen = (*seen, mod.__name__)
        attrs = {}
        for name in sorted(names):
            if name.startswith("__"):
                continue
            value = mod.__dict__.get(name, ABSENT)
            if node is not None:
                self._read(node, "item", mod.__dict__, name, value)
            if value is ABSENT:
                continue
            attrs[name] = (self.module(value, names, node, seen) if isinstance(value, types.ModuleType)
                           else self.canon(value))
        return {"module": mod.__name__, "attrs": attrs}


def _qualname(obj):
    return getattr(obj, "__qualname__", None) or getattr(obj, "__name__", None) or type(obj).__qualname__


def _name_of(obj):
    return f"{getattr(obj, '__module__', None) or '?'}.{_qualname(obj)}"
