"""The walk behind every cache key: canonical forms of values and digests of the code they reach.

Code (functions, classes, methods, the modules they read) is a graph with cycles — a method names
its own class, two helpers call each other.  The walk collects one *node* per code object, its
form holding references to the nodes it reaches, and digests the graph one strongly connected
component at a time (Tarjan's algorithm): a component's members are digested together, each
reference inside it by name, each reference out of it by the digest already computed.  So the
digest of a piece of code is the same wherever the walk reached it from, and can be memoised.

Digests are remembered across walks, for the life of the process, with what they were read from:
each global, class member, default, closure cell and module attribute (by identity) and, for a
mutable value, its shape (its elements by identity).  A remembered digest is reused only when every
one of those reads still gives the same thing, for it and for all the code it reaches — so a
module constant rebound in a notebook, a dict changed in place or a method patched onto a class is
seen, and an unchanged pipeline's keys cost a few identity checks.
"""

import builtins
import functools
import hashlib
import importlib
import importlib.util
import json
import sys
import types

import numpy as np

from arlo_dag.identity.code_identity import _KIND as _LIBRARY_KINDS
from arlo_dag.identity.code_identity import code_digest as _code_digest
from arlo_dag.identity.code_identity import code_references, is_library_file, library_of
from arlo_dag.identity.code_memo import (
    ABSENT,
    CODE_TYPES,
    REMEMBERED,
    ComponentChecks,
    Remembered,
    fingerprint_of,
    is_frozen,
)
from arlo_dag.identity.value_forms import (
    LAZY_LIBRARIES,
    Unhashable,
    canonical,
    instance_state,
    is_pure_python,
    register_lazy_types,
)

__all__ = ["Walk", "digest_of", "CODE_TYPES"]

_MAX_DEPTH = 200
_SKIPPED_CLASS_MEMBERS = frozenset({"__dict__", "__weakref__", "__module__", "__qualname__", "__doc__", "_abc_impl",
                                    "__parameters__", "__orig_bases__", "__annotations__", "__firstlineno__",
                                    "__static_attributes__", "__slotnames__"})
_DUNDER_GLOBALS = frozenset({"__builtins__", "__name__", "__file__", "__spec__", "__loader__", "__package__",
                             "__cached__", "__doc__"})


class _Node:
    """One code object of a walk: its form (with references to other nodes) and, once known, its digest."""

    __slots__ = ("obj", "name", "form", "digest", "index", "low", "on_stack", "reads", "children", "libs")

    def __init__(self, obj, name, index):
        self.obj, self.name, self.index, self.low = obj, name, index, index
        self.form = self.digest = None
        self.on_stack = True
        self.reads, self.children, self.libs = [], [], set()


class _Ref:
    """A reference, inside a form, to a node whose digest may not be known yet."""

    __slots__ = ("node",)

    def __init__(self, node):
        self.node = node

    @property
    def name(self):
        return self.node.name


def _dumps(form, inside=None):
    """JSON of a form: references by digest, or by name for members of the component ``inside``."""

    def resolve(ref):
        node = ref.node
        if inside is not None and id(node) in inside:
            return {"scc": node.name}
        return node.digest

    return json.dumps(form, sort_keys=True, separators=(",", ":"), default=resolve)


def digest_of(form):
    """The sha256 of a canonical form (all its code digested)."""
    return hashlib.sha256(_dumps(form).encode()).hexdigest()


def _content_digest(value):
    try:
        return digest_of(Walk().canon(value))
    except (Unhashable, RecursionError):
        return None


# -- the walk ---------------------------------------------------------------------------------------------
class Walk:
    """One hashing pass (see the module docstring).

    Args:
        trace (bool, False): keep, per user function and class reached, its digest and what it
            calls (``--explain`` compares them between runs).
    """

    def __init__(self, trace=False):
        register_lazy_types()
        self.depth = 0
        self.nodes = {}  # id(obj) -> _Node, for every code object of this walk
        self.keep = []  # objects whose ids are keys here stay alive for the pass
        self.trace = {} if trace else None
        self._stack = []  # Tarjan's stack of nodes
        self._open = []  # nodes being walked (the call path)
        self._objects = [[]]  # ids of plain objects being walked (to cut their cycles), per code node
        self._counter = 0
        self.validated = {}  # id(component) -> bool, remembered components checked in this pass
        self.top = []  # nodes referenced from outside any code (see :meth:`reached`)
        self._closures = {}  # id(top node's object) -> {id(obj): node} of all it reaches, this walk

    def reached(self, roots):
        """The nodes reachable from ``roots`` (nodes), each once.

        The closure of each root is computed once per walk and remembered (``roots`` are top-level
        nodes, fully walked when they are returned, so their closures no longer change): the stages
        of one plan share most of their code, and each asks for its own roots' closure.
        """
        out = {}
        closures = self._closures
        for root in roots:
            closure = closures.get(id(root.obj))
            if closure is None:
                closure = closures[id(root.obj)] = self._closure_of(root)
            out.update(closure)
        return list(out.values())

    def _closure_of(self, root):
        out, todo, nodes = {}, [root], self.nodes
        while todo:
            node = todo.pop()
            key = id(node.obj)
            if key in out:
                continue
            out[key] = node
            todo.extend(nodes[id(c)] for c in node.children if id(c) in nodes)
        return out

    # -- values -----------------------------------------------------------------------------------------
    def canon(self, value):
        self.depth += 1
        try:
            if self.depth > _MAX_DEPTH:
                raise Unhashable("value nested too deeply")
            return canonical(value, self)
        finally:
            self.depth -= 1

    def generic(self, value):
        if type(value) in CODE_TYPES or isinstance(value, CODE_TYPES):
            return {"code": self.code(value)}
        cls = type(value)
        custom = getattr(cls, "__arlo_hash__", None)
        if custom is not None:
            return {"custom": self.code(cls), "value": self.canon(custom(value))}
        if cls.__module__.partition(".")[0] in LAZY_LIBRARIES:
            register_lazy_types()
            handler = canonical.dispatch(cls)
            if handler is not canonical.dispatch(object):
                return handler(value, self)
        if not is_pure_python(cls):
            raise Unhashable(f"cannot hash a {cls.__module__}.{cls.__qualname__}: its state lives outside Python "
                             "(register a hasher for it with arlo_dag.identity.hashing.register_hasher)")
        path = self._objects[-1]
        if id(value) in path:
            return {"cycle": len(path) - path.index(id(value))}
        path.append(id(value))
        self.keep.append(value)
        try:
            return {"object": self.code(cls), "state": self.canon(instance_state(value))}
        finally:
            path.pop()

    # -- code -------------------------------------------------------------------------------------------
    def code(self, obj):
        """A reference to the node of a function, class, method or other callable (digested later)."""
        key = id(obj)
        node = self.nodes.get(key)
        parent = self._open[-1] if self._open else None
        if node is None:
            node = self.nodes[key] if self._remembered_holds(obj) else self._walk_node(obj)
        if parent is not None:
            parent.children.append(node.obj)
            if node.on_stack:  # a node of the component being built (its low is at most its index)
                parent.low = min(parent.low, node.low)
        else:
            self.top.append(node)
        return _Ref(node)

    def _walk_node(self, obj):
        key = id(obj)
        node = _Node(obj, _name_of(obj), self._counter)
        self._counter += 1
        self.nodes[key] = node
        self.keep.append(obj)
        self._stack.append(node)
        self._open.append(node)
        self._objects.append([])
        try:
            node.form = self._code_form(obj, node)
        finally:
            self._open.pop()
            self._objects.pop()
        if node.low == node.index:
            self._close_component(node)
        return node

    def _close_component(self, root):
        members = []
        while True:
            n = self._stack.pop()
            n.on_stack = False
            members.append(n)
            if n is root:
                break
        inside = {id(m) for m in members}
        if len(members) == 1 and not any(c is root.obj for c in root.children):
            root.digest = hashlib.sha256(_dumps(root.form).encode()).hexdigest()
        else:
            local = sorted(((m.name, _dumps(m.form, inside), m) for m in members), key=lambda t: t[:2])
            whole = hashlib.sha256(json.dumps([[n, f] for n, f, _ in local]).encode()).hexdigest()
            for name, form, m in local:
                m.digest = hashlib.sha256(f"{whole}:{name}:{hashlib.sha256(form.encode()).hexdigest()}".encode()
                                          ).hexdigest()
        component = tuple(m.obj for m in members)
        entries = []
        for m in members:
            entry = None
            if "lib" not in m.form:
                entry = {"digest": m.digest, "calls": sorted({_name_of(c) for c in m.children}),
                         "libs": sorted(m.libs)}
                if self.trace is not None:
                    self.trace[m.name] = entry
            entries.append(Remembered(m, entry, component))
        checks = ComponentChecks(entries)
        for e in entries:
            e.checks = checks
            REMEMBERED[id(e.obj)] = e

    def _remembered_holds(self, obj):
        """True when the digest remembered for ``obj`` (if any) still holds; see :meth:`_still_valid`."""
        remembered = REMEMBERED.get(id(obj))
        return remembered is not None and remembered.obj is obj and self._still_valid(remembered)

    def _still_valid(self, remembered):
        """True when ``remembered``, the component it was digested with, and all the code they reach
        still hold; the nodes of this walk are then filled from them.  Components form a DAG, so the
        check recurses over it without cycles."""
        component = remembered.component
        key = id(component)
        done = self.validated.get(key)
        if done is not None:
            return done
        checks = remembered.checks
        ok = checks is not None and checks.own_reads_hold(_content_digest)
        if ok:
            holds = self._remembered_holds
            for child in checks.children:
                if not holds(child):
                    ok = False
                    break
        self.validated[key] = ok
        if ok:
            for _, e in checks.members:
                self._adopt(e)
        return ok

    def _adopt(self, remembered):
        key = id(remembered.obj)
        if key in self.nodes:
            return
        node = _Node(remembered.obj, remembered.name, -1)
        node.on_stack = False
        node.digest, node.children, node.libs = remembered.digest, remembered.children, remembered.libs
        self.nodes[key] = node
        self.keep.append(remembered.obj)
        if self.trace is not None and remembered.trace is not None:
            self.trace[remembered.name] = remembered.trace

    def _read(self, node, kind, holder, name, value):
        node.reads.append((kind, holder, name, value))
        if not is_frozen(value):
            node.reads.append(("mutable", value, None, fingerprint_of(value, _content_digest)))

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
