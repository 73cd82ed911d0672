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
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from arlo_dag.identity.code_identity import _KIND as _LIBRARY_KINDS
from arlo_dag.identity.code_identity import (
    DynamicLookup,
    code_references,
    dynamic_lookups,
    is_library_file,
    library_of,
)
from arlo_dag.identity.code_identity import code_digest as _code_digest
from arlo_dag.identity.code_memo import ABSENT
from arlo_dag.identity.code_nodes import Form, Node, Ref
from arlo_dag.identity.value_forms import Unhashable

__all__ = ["CodeForms"]

_SKIPPED_CLASS_MEMBERS = frozenset({"__dict__", "__weakref__", "__module__", "__qualname__", "__doc__", "_abc_impl",
                                    "__parameters__", "__orig_bases__", "__annotations__", "__firstlineno__",
                                    "__static_attributes__", "__slotnames__"})
_FRAMEWORK = "arlo_dag"
_DUNDER_GLOBALS = frozenset({"__builtins__", "__name__", "__file__", "__spec__", "__loader__", "__package__",
                             "__cached__", "__doc__"})
_ATTR_LOOKUPS = ("getattr", "setattr", "hasattr", "delattr", "vars")


class _Widened(NamedTuple):
    """What a function's run-time lookups add to its key (see :meth:`CodeForms._dynamic_form`)."""

    names: set[str]  # names spelled out as literals: they join the names the code reads
    imports: list[tuple[str, int]]  # ``(module, level)`` of modules imported by a literal name
    widened: dict[str, Form]  # a whole module (or the function's globals) by label


class CodeForms:
    """The form builders of a :class:`~arlo_dag.identity.code_walk.Walk` (one job: code -> form)."""

    if TYPE_CHECKING:  # supplied by the walk
        def canon(self, value: object) -> Form: ...

        def code(self, obj: object) -> Ref: ...

        def _read(self, node: Node, kind: str, holder: object, name: object, value: object) -> None: ...

    def _code_form(self, obj: object, node: Node) -> Form:
        """The form of one code object (a class, a function, a method, a builtin...).

        Raises:
            Unhashable: when it cannot be identified, or reads a value that cannot be hashed.
        """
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
            ufunc_lib = self._library(node, "numpy")
            if ufunc_lib is not None:
                node.libs.add(ufunc_lib)
            return {"ufunc": obj.__name__, "lib": ufunc_lib}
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

    def _library(self, node: Node | None, modname: str | None) -> str | None:
        """:func:`library_of`, noted as a read on ``node`` (a test may stand in another version)."""
        lib = library_of(modname)
        if node is not None:
            node.reads.append(("item", _LIBRARY_KINDS, modname, lib))
        return lib

    def _library_form(self, obj: object, module: str | None, node: Node | None = None) -> dict[str, str] | None:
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

    def _class_form(self, cls: type, node: Node) -> Form:
        """A class by its bases, metaclass and members (a library class by its distribution)."""
        lib = self._library_form(cls, cls.__module__, node)
        if lib is not None:
            node.libs.add(lib["lib"])
            return lib
        node.reads.append(("keys", cls, None, tuple(cls.__dict__)))
        self._read(node, "attr", cls, "__bases__", cls.__bases__)
        members: dict[str, Form] = {}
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

    def _function_form(self, fn: types.FunctionType, node: Node) -> Form:
        """A function by its code, what its run-time lookups add, its attributes, defaults and closure, the
        module-level values it reads and the modules it imports (a library function by its distribution,
        with the user code it carries).

        Raises:
            Unhashable: when one of those values cannot be hashed (the message names it).
        """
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
        form: dict[str, Form] = {"function": _qualname(fn), "code": _code_digest(code, skip_doc)}
        dynamic = self._dynamic_form(fn, code, glb, node)
        if dynamic is not None:
            names, imports = names | dynamic.names, (*imports, *dynamic.imports)
            if dynamic.widened:
                form["widened"] = dynamic.widened
        form.update(self._function_values(fn, node))
        reads = self._globals_read(fn, glb, names, node)
        if reads:
            form["globals"] = reads
        if imports:
            form["imports"] = [self._import_form(mod, level, glb, names, node) for mod, level in imports]
        return form

    def _function_values(self, fn: types.FunctionType, node: Node) -> dict[str, Form]:
        """The values a function carries: its attributes, defaults, keyword defaults and closure cells.

        Raises:
            Unhashable: an attribute (or another of these values) cannot be hashed.
        """
        form: dict[str, Form] = {}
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
            form["closure"] = self._closure_form(fn, node)
        return form

    def _closure_form(self, fn: types.FunctionType, node: Node) -> list[list[Form]]:
        """``[name, form]`` of each closure cell of ``fn`` (``'<empty>'`` for a cell not assigned yet)."""
        cells: list[list[Form]] = []
        for var, cell in zip(fn.__code__.co_freevars, fn.__closure__ or ()):
            try:
                contents = cell.cell_contents
            except ValueError:  # an empty cell (a name assigned later)
                self._read(node, "attr", cell, "cell_contents", ABSENT)
                cells.append([var, "<empty>"])
                continue
            self._read(node, "attr", cell, "cell_contents", contents)
            cells.append([var, self.canon(contents)])
        return cells

    def _globals_read(self, fn: types.FunctionType, glb: Mapping[str, Any], names: Iterable[str],
                      node: Node) -> dict[str, Form]:
        """The forms of the module-level values a function reads (by name; a module by what is read of it).

        Raises:
            Unhashable: one of them cannot be hashed.
        """
        reads: dict[str, Form] = {}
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
        return reads

    def _carried(self, fn: types.FunctionType, node: Node) -> dict[str, Form]:
        """The user code a library function holds: a decorator's wrapper (``functools.wraps``' ``__wrapped__``,
        torch's ``no_grad``, ``contextlib.contextmanager``), a dispatch registry (``singledispatch``), a
        closure cell or an attribute holding user functions or classes.  Library state beside them (locks,
        caches) is left out."""
        out: dict[str, Any] = {}
        attrs = getattr(fn, "__dict__", None) or {}
        for k in sorted(attrs):
            v = attrs[k]
            if k == "__wrapped__" or _carries_user_code(v):
                self._read(node, "item", attrs, k, v)
                out.setdefault("attrs", {})[k] = self.canon(v)
        if getattr(fn, "__closure__", None):
            for var, cell in zip(fn.__code__.co_freevars, fn.__closure__ or ()):
                try:
                    contents = cell.cell_contents
                except ValueError:
                    continue
                if _carries_user_code(contents):
                    self._read(node, "attr", cell, "cell_contents", contents)
                    out.setdefault("closure", []).append([var, self.canon(contents)])
        return out

    def _dynamic_form(self, fn: types.FunctionType, code: types.CodeType, glb: dict[str, Any],
                      node: Node) -> _Widened | None:
        """What a function's run-time lookups add to its key (see :func:`dynamic_lookups`), or None.

        Returns a :class:`_Widened` ``(names, imports, widened)``: names spelled out as literals
        (``getattr(mod, 'f')``, ``globals()['X']``, the names of an ``eval`` of a literal string) join the names the code reads;
        a module imported by a literal name (``importlib.import_module('pkg.mod')``) joins its imports;
        a computed name on a known module hashes that whole module (``widened``); a computed name whose
        target cannot be known (``importlib.import_module(name)``, ``eval(text)``) hashes the function's
        whole module and asks the engine to record every user module loaded while the stage runs.
        Each widening is noted on the node (``--explain`` shows it).

        Args:
            fn (function): the function; code (types.CodeType): its code; glb (dict): its globals;
            node (Node): its node.

        Raises:
            Unhashable: a module hashed whole holds a value that cannot be hashed.
        """
        module = glb.get("__name__") or ""
        if module.partition(".")[0] == _FRAMEWORK:
            return None  # the engine's own lookups (the hasher importing what it hashes) read nothing a stage depends on
        lookups = dynamic_lookups(code)
        if not lookups:
            return None
        found = _Widened(set(), [], {})
        where_fn = f"{glb.get('__name__') or '?'}.{_qualname(fn)}"
        for d in lookups:
            where = f"{where_fn} (line {d.line})"
            if d.kind in _ATTR_LOOKUPS:
                self._attr_lookup(d, where, glb, node, found)
            elif d.kind == "globals":
                self._globals_lookup(d, where, fn, glb, node, found)
            elif d.kind in ("import_module", "__import__"):
                self._import_lookup(d, where, glb, node, found)
            else:  # eval / exec
                self._eval_lookup(d, where, fn, glb, node, found)
        return found

    def _attr_lookup(self, d: DynamicLookup, where: str, glb: dict[str, Any], node: Node,
                     found: _Widened) -> None:
        """``getattr(target, name)`` and its kin: a literal name is read; a computed name on a user module
        hashes that whole module."""
        if isinstance(d.name, str):
            found.names.add(d.name)
        elif d.target is not None:
            target = _resolve(glb, d.target)
            if isinstance(target, types.ModuleType) and library_of(target.__name__) is None:
                label = ".".join(d.target)
                if label not in found.widened:
                    found.widened[label] = self.module_whole(target, node)
                    node.dynamic.append({"where": where, "what": f"{d.kind}({label}, <computed name>)",
                                         "action": f"the whole module {target.__name__} is in the key"})

    def _globals_lookup(self, d: DynamicLookup, where: str, fn: types.FunctionType, glb: dict[str, Any],
                        node: Node, found: _Widened) -> None:
        """``globals()[name]``: a literal name is read; a computed one hashes every module-level value."""
        if isinstance(d.name, str):
            found.names.add(d.name)
        elif "<globals>" not in found.widened:
            found.widened["<globals>"] = self._whole_globals(fn, glb, node)
            node.dynamic.append({"where": where, "what": "globals()[<computed name>]",
                                 "action": "every module-level value of its module is in the key"})

    def _import_lookup(self, d: DynamicLookup, where: str, glb: dict[str, Any], node: Node,
                       found: _Widened) -> None:
        """``importlib.import_module(name)``, ``__import__(name)``: a literal (or module-level constant)
        absolute name joins the imports; otherwise every user module loaded is recorded."""
        name = d.name
        if isinstance(name, tuple):
            value = glb.get(name[1], ABSENT)
            self._read(node, "item", glb, name[1], value)
            name = value if isinstance(value, str) else None
        if isinstance(name, str) and not name.startswith("."):
            found.imports.append((name, 0))
        else:
            node.dynamic.append({"where": where, "what": f"{d.kind}(<computed name>)",
                                 "action": "every user module loaded when the stage ends is recorded",
                                 "observe": True})

    def _eval_lookup(self, d: DynamicLookup, where: str, fn: types.FunctionType, glb: dict[str, Any],
                     node: Node, found: _Widened) -> None:
        """``eval`` / ``exec``: a literal source adds the names and imports of its code; a computed one
        hashes every module-level value and records every user module loaded."""
        compiled = _compiled(d) if isinstance(d.name, str) else None
        if compiled is not None:
            more, more_imports = code_references(compiled)
            found.names.update(more)
            found.imports.extend(more_imports)
            return
        if "<globals>" not in found.widened:
            found.widened["<globals>"] = self._whole_globals(fn, glb, node)
        node.dynamic.append({"where": where, "what": f"{d.kind}(<computed source>)",
                             "action": "its module's values are in the key and every user module loaded "
                                       "when the stage ends is recorded", "observe": True})

    def module_whole(self, mod: types.ModuleType, node: Node) -> Form:
        """A user module by every one of its module-level values (for code that looks names up in it by a
        computed name); a library module by its distribution.

        Raises:
            Unhashable: one of the module's values cannot be hashed.
        """
        lib = self._library(node, mod.__name__)
        if lib is not None:
            node.libs.add(lib)
            return {"module": mod.__name__, "lib": lib}
        node.reads.append(("keys", mod, None, tuple(mod.__dict__)))
        return {"module": mod.__name__, "whole": self._values_of(mod.__dict__, node, f"module {mod.__name__}")}

    def _whole_globals(self, fn: types.FunctionType, glb: dict[str, Any], node: Node) -> dict[str, Form]:
        """Every module-level value of a function's globals (for code that looks names up in them)."""
        mod = sys.modules.get(glb.get("__name__") or "")
        if mod is not None and getattr(mod, "__dict__", None) is glb:
            node.reads.append(("keys", mod, None, tuple(glb)))
        else:
            node.reads.append(("mutable", glb, None, ("shape", ("keys", tuple(glb)))))
        return self._values_of(glb, node, f"the globals of {_qualname(fn)}")

    def _values_of(self, namespace: Mapping[str, Any], node: Node, what: str) -> dict[str, Form]:
        """The forms of a namespace's values (dunder names left out), ``what`` named in the error.

        Raises:
            Unhashable: a value cannot be hashed.
        """
        out: dict[str, Form] = {}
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

    def _import_form(self, modname: str, level: int, glb: Mapping[str, Any], names: Iterable[str],
                     node: Node) -> Form:
        """An ``import`` inside a function: a library by its distribution, a user module by what the code
        reads of it.

        Raises:
            Unhashable: the module cannot be imported, or a value read of it cannot be hashed.
        """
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

    def module(self, mod: types.ModuleType, names: Iterable[str], node: Node | None = None,
               seen: tuple[str, ...] = ()) -> Form:
        """A module: libraries by distribution; user modules by the attributes the code reads of them.

        Args:
            mod (module): the module.
            names (iterable of str): every name the code reads, so ``pkg.sub.helper`` is followed through ``sub``.
            node (_Node, None): the node the reads are noted on (None: not noted).
            seen (tuple[str], ()): the modules being formed already (a cycle of imports stops there).

        Raises:
            Unhashable: a value read of it cannot be hashed.
        """
        lib = self._library(node, mod.__name__)
        if lib is not None:
            if node is not None:
                node.libs.add(lib)
            return {"module": mod.__name__, "lib": lib}
        if mod.__name__ in seen:
            return {"module": mod.__name__, "seen": True}
        seen = (*seen, mod.__name__)
        attrs: dict[str, Form] = {}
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


def _compiled(d: DynamicLookup) -> types.CodeType | None:
    """The code of the literal source an ``eval`` / ``exec`` lookup names, None when it does not compile."""
    try:
        return compile(d.name, "<string>", "eval" if d.kind == "eval" else "exec")
    except (SyntaxError, ValueError):
        return None


def _resolve(namespace: Mapping[str, Any], dotted: tuple[str, ...]) -> object:
    """The object a dotted global names in ``namespace`` (``('pkg', 'sub')`` -> ``namespace['pkg'].sub``),
    or None."""
    value = namespace.get(dotted[0], ABSENT)
    for attr in dotted[1:]:
        if value is ABSENT:
            break
        value = getattr(value, attr, ABSENT)
    return None if value is ABSENT else value


def _made_outside_library(filename: object) -> bool:
    """True for the file name of code made by ``exec`` or a notebook (``<string>``) or in a user file; False
    for library files and for the relative source names compiled extensions give (Cython's ``pkg/x.pyx``)."""
    if not isinstance(filename, str) or not filename:
        return True
    if filename.startswith("<"):
        return not filename.startswith("<frozen ")
    return os.path.isabs(filename) and not is_library_file(filename)


def _is_user_code(value: object) -> bool:
    """True for a function, class, method or partial whose code is project or user code."""
    if isinstance(value, types.FunctionType):
        return not is_library_file(value.__code__.co_filename)
    if isinstance(value, type):
        return library_of(value.__module__) is None
    if isinstance(value, (types.MethodType, staticmethod, classmethod)):
        return _is_user_code(value.__func__)
    if isinstance(value, functools.partial):
        return _is_user_code(value.func)
    return False


def _carries_user_code(value: object, depth: int = 0) -> bool:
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


def _qualname(obj: object) -> str:
    """``obj``'s qualified name (its name, or its class's qualified name, when it has none)."""
    return getattr(obj, "__qualname__", None) or getattr(obj, "__name__", None) or type(obj).__qualname__


def _name_of(obj: object) -> str:
    """``module.qualname`` of a code object (``?`` for the module when it has none)."""
    return f"{getattr(obj, '__module__', None) or '?'}.{_qualname(obj)}"
