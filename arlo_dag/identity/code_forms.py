"""How the walk forms each kind of code: a class, a function (its code object, globals, defaults,
closure), a library object (by name and distribution version), a module imported inside a function.

:class:`CodeForms` is mixed into :class:`~arlo_dag.identity.code_walk.Walk`, which supplies ``canon``,
``code``, ``_read`` and the walk's state; this module only builds forms."""

import builtins
import functools
import importlib
import importlib.util
import os
import sys
import types

import numpy as np

from arlo_dag.identity.code_identity import _KIND as _LIBRARY_KINDS
from arlo_dag.identity.code_identity import code_digest as _code_digest
from arlo_dag.identity.code_identity import code_references, dynamic_lookups, is_library_file, library_of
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
_FRAMEWORK = "arlo_dag"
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
                if code is not None and _made_outside_library(code.co_filename):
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

    def _function_form(self, fn, node):  # noqa: C901
        glb = fn.__globals__
        module = glb.get("__name__") if isinstance(glb, dict) else None
        lib = self._library_form(fn, module, node) if module else None
        if lib is not None:
            node.libs.add(lib["lib"])
            carried = self._carried(fn, node)
            return {**lib, "carries": carried} if carried else lib
        for attr in ("__code__", "__defaults__", "__kwdefaults__", "__closure__", "__dict__"):
            self._read(node, "attr", fn, attr, getattr(fn, attr))
        code = fn.__code__
        skip_doc = fn.__doc__ is not None and bool(code.co_consts) and code.co_consts[0] is fn.__doc__
        names, imports = code_references(code)
        form = {"function": _qualname(fn), "code": _code_digest(code, skip_doc)}
        dynamic = self._dynamic_form(fn, code, glb, node)
        if dynamic is not None:
            more_names, more_imports, widened = dynamic
            names, imports = names | more_names, (*imports, *more_imports)
            if widened:
                form["widened"] = widened
        if fn.__dict__:
            try:
                form["attrs"] = self.canon(dict(fn.__dict__))
            except Unhashable as exc:
                raise Unhashable(f"{_qualname(fn)} carries an attribute that cannot be hashed: {exc}") from None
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

    def _carried(self, fn, node):
        """The user code a library function holds: a decorator's wrapper (``functools.wraps``' ``__wrapped__``,
        torch's ``no_grad``, ``contextlib.contextmanager``), a dispatch registry (``singledispatch``), a
        closure cell or an attribute holding user functions or classes.  Library state beside them (locks,
        caches) is left out."""
        out = {}
        attrs = getattr(fn, "__dict__", None) or {}
        for k in sorted(attrs):
            v = attrs[k]
            if k == "__wrapped__" or _carries_user_code(v):
                self._read(node, "item", attrs, k, v)
                out.setdefault("attrs", {})[k] = self.canon(v)
        if getattr(fn, "__closure__", None):
            for var, cell in zip(fn.__code__.co_freevars, fn.__closure__):
                try:
                    contents = cell.cell_contents
                except ValueError:
                    continue
                if _carries_user_code(contents):
                    self._read(node, "attr", cell, "cell_contents", contents)
                    out.setdefault("closure", []).append([var, self.canon(contents)])
        return out

    def _dynamic_form(self, fn, code, glb, node):  # noqa: C901
        """What a function's run-time lookups add to its key (see :func:`dynamic_lookups`), or None.

        Returns ``(names, imports, widened)``: names spelled out as literals (``getattr(mod, 'f')``,
        ``globals()['X']``, the names of an ``eval`` of a literal string) join the names the code reads;
        a module imported by a literal name (``importlib.import_module('pkg.mod')``) joins its imports;
        a computed name on a known module hashes that whole module (``widened``); a computed name whose
        target cannot be known (``importlib.import_module(name)``, ``eval(text)``) hashes the function's
        whole module and asks the engine to record every user module loaded while the stage runs.
        Each widening is noted on the node (``--explain`` shows it).
        """
        module = glb.get("__name__") or ""
        if module.partition(".")[0] == _FRAMEWORK:
            return None  # the engine's own lookups (the hasher importing what it hashes) read nothing a stage depends on
        lookups = dynamic_lookups(code)
        if not lookups:
            return None
        names, imports, widened = set(), [], {}
        where_fn = f"{glb.get('__name__') or '?'}.{_qualname(fn)}"
        for d in lookups:
            where = f"{where_fn} (line {d.line})"
            if d.kind in ("getattr", "setattr", "hasattr", "delattr", "vars"):
                if isinstance(d.name, str):
                    names.add(d.name)
                elif d.target is not None:
                    target = _resolve(glb, d.target)
                    if isinstance(target, types.ModuleType) and library_of(target.__name__) is None:
                        label = ".".join(d.target)
                        if label not in widened:
                            widened[label] = self.module_whole(target, node)
                            node.dynamic.append({"where": where, "what": f"{d.kind}({label}, <computed name>)",
                                                 "action": f"the whole module {target.__name__} is in the key"})
            elif d.kind == "globals":
                if isinstance(d.name, str):
                    names.add(d.name)
                elif "<globals>" not in widened:
                    widened["<globals>"] = self._whole_globals(fn, glb, node)
                    node.dynamic.append({"where": where, "what": "globals()[<computed name>]",
                                         "action": "every module-level value of its module is in the key"})
            elif d.kind in ("import_module", "__import__"):
                name = d.name
                if isinstance(name, tuple):
                    value = glb.get(name[1], ABSENT)
                    self._read(node, "item", glb, name[1], value)
                    name = value if isinstance(value, str) else None
                if isinstance(name, str) and not name.startswith("."):
                    imports.append((name, 0))
                else:
                    node.dynamic.append({"where": where, "what": f"{d.kind}(<computed name>)",
                                         "action": "every user module loaded when the stage ends is recorded",
                                         "observe": True})
            else:  # eval / exec
                compiled = None
                if isinstance(d.name, str):
                    try:
                        compiled = compile(d.name, "<string>", "eval" if d.kind == "eval" else "exec")
                    except (SyntaxError, ValueError):
                        compiled = None
                if compiled is not None:
                    more, more_imports = code_references(compiled)
                    names |= more
                    imports.extend(more_imports)
                    continue
                if "<globals>" not in widened:
                    widened["<globals>"] = self._whole_globals(fn, glb, node)
                node.dynamic.append({"where": where, "what": f"{d.kind}(<computed source>)",
                                     "action": "its module's values are in the key and every user module loaded "
                                               "when the stage ends is recorded", "observe": True})
        return names, imports, widened

    def module_whole(self, mod, node):
        """A user module by every one of its module-level values (for code that looks names up in it by a
        computed name); a library module by its distribution."""
        lib = self._library(node, mod.__name__)
        if lib is not None:
            node.libs.add(lib)
            return {"module": mod.__name__, "lib": lib}
        node.reads.append(("keys", mod, None, tuple(mod.__dict__)))
        return {"module": mod.__name__, "whole": self._values_of(mod.__dict__, node, f"module {mod.__name__}")}

    def _whole_globals(self, fn, glb, node):
        mod = sys.modules.get(glb.get("__name__") or "")
        if mod is not None and getattr(mod, "__dict__", None) is glb:
            node.reads.append(("keys", mod, None, tuple(glb)))
        else:
            node.reads.append(("mutable", glb, None, ("shape", ("keys", tuple(glb)))))
        return self._values_of(glb, node, f"the globals of {_qualname(fn)}")

    def _values_of(self, namespace, node, what):
        out = {}
        for k in sorted(namespace):
            if k in _DUNDER_GLOBALS or (k.startswith("__") and k != "__getattr__"):
                continue
            v = namespace[k]
            self._read(node, "item", namespace, k, v)
            try:
                out[k] = self.module(v, frozenset(), node) if isinstance(v, types.ModuleType) else self.canon(v)
            except Unhashable as exc:
                raise Unhashable(f"{what} is hashed whole (a name is looked up in it at run time), and its value "
                                 f"{k!r} cannot be hashed: {exc}") from None
        return out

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
                hook = mod.__dict__.get("__getattr__", ABSENT)  # PEP 562: the module computes the name
                if node is not None:
                    self._read(node, "item", mod.__dict__, "__getattr__", hook)
                if hook is not ABSENT:
                    attrs[name] = {"module_getattr": self.canon(hook)}
                continue
            attrs[name] = (self.module(value, names, node, seen) if isinstance(value, types.ModuleType)
                           else self.canon(value))
        return {"module": mod.__name__, "attrs": attrs}


def _resolve(namespace, dotted):
    """The object a dotted global names in ``namespace`` (``('pkg', 'sub')`` -> ``namespace['pkg'].sub``),
    or None."""
    value = namespace.get(dotted[0], ABSENT)
    for attr in dotted[1:]:
        if value is ABSENT:
            break
        value = getattr(value, attr, ABSENT)
    return None if value is ABSENT else value


def _made_outside_library(filename):
    """True for the file name of code made by ``exec`` or a notebook (``<string>``) or in a user file; False
    for library files and for the relative source names compiled extensions give (Cython's ``pkg/x.pyx``)."""
    if not isinstance(filename, str) or not filename:
        return True
    if filename.startswith("<"):
        return not filename.startswith("<frozen ")
    return os.path.isabs(filename) and not is_library_file(filename)


def _is_user_code(value):
    if isinstance(value, types.FunctionType):
        return not is_library_file(value.__code__.co_filename)
    if isinstance(value, type):
        return library_of(value.__module__) is None
    if isinstance(value, (types.MethodType, staticmethod, classmethod)):
        return _is_user_code(value.__func__)
    if isinstance(value, functools.partial):
        return _is_user_code(value.func)
    return False


def _carries_user_code(value, depth=0):
    """True when ``value`` is, or holds one level down, a user function or class (or a library function
    that itself wraps one)."""
    if _is_user_code(value):
        return True
    if isinstance(value, types.FunctionType) and "__wrapped__" in getattr(value, "__dict__", {}):
        return True
    if depth < 2 and isinstance(value, (dict, types.MappingProxyType)):
        return any(_carries_user_code(k, depth + 1) or _carries_user_code(v, depth + 1) for k, v in value.items())
    if depth < 2 and isinstance(value, (list, tuple, set, frozenset)):
        return any(_carries_user_code(v, depth + 1) for v in value)
    cls = type(value)
    return not isinstance(value, type) and getattr(cls, "__module__", None) not in (None, "builtins") \
        and library_of(cls.__module__) is None


def _qualname(obj):
    return getattr(obj, "__qualname__", None) or getattr(obj, "__name__", None) or type(obj).__qualname__


def _name_of(obj):
    return f"{getattr(obj, '__module__', None) or '?'}.{_qualname(obj)}"
