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
one of those reads still gives the same thing, for it and for all the code it reaches, and each
piece of code it reaches still has the digest it was digested with (another walk may have digested
it again since, after one of its reads changed) — so a module constant rebound in a notebook, a dict
changed in place or a method patched onto a class is seen, and an unchanged pipeline's keys cost a
few identity checks.
"""

import hashlib
import json
from collections.abc import Iterable
from typing import Any

from arlo_dag.identity.code_forms import CodeForms, _name_of
from arlo_dag.identity.code_memo import (
    CODE_TYPES,
    REMEMBERED,
    ComponentChecks,
    Remembered,
    fingerprint_of,
    is_frozen,
)
from arlo_dag.identity.code_nodes import Form, Node, Ref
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


def _dumps(form: Form, inside: set[int] | None = None) -> str:
    """JSON of a form: references by digest, or by name for members of the component ``inside``.

    Args:
        form: a canonical form.
        inside (set[int], None): the ids of the nodes of the component being digested.
    """

    def resolve(ref: Ref) -> object:
        node = ref.node
        if inside is not None and id(node) in inside:
            return {"scc": node.name}
        return node.digest

    return json.dumps(form, sort_keys=True, separators=(",", ":"), default=resolve)


def digest_of(form: Form) -> str:
    """The sha256 of a canonical form (all its code digested).

    Args:
        form: a canonical form (as :meth:`Walk.canon` returns it).
    """
    return hashlib.sha256(_dumps(form).encode()).hexdigest()


def _content_digest(value: object) -> str | None:
    """The digest of ``value`` by a walk of its own, None when it cannot be hashed."""
    try:
        return digest_of(Walk().canon(value))
    except (Unhashable, RecursionError):
        return None


# -- the walk ---------------------------------------------------------------------------------------------
class Walk(CodeForms):
    """One hashing pass (see the module docstring).

    Args:
        trace (bool, False): keep, per user function and class reached, its digest and what it
            calls (``--explain`` compares them between runs).
    """

    def __init__(self, trace: bool = False) -> None:
        register_lazy_types()
        self.depth = 0
        self.nodes: dict[int, Node] = {}  # id(obj) -> Node, for every code object of this walk
        self.keep: list[object] = []  # objects whose ids are keys here stay alive for the pass
        self.trace: dict[str, dict[str, Any]] | None = {} if trace else None
        self._stack: list[Node] = []  # Tarjan's stack of nodes
        self._open: list[Node] = []  # nodes being walked (the call path)
        self._objects: list[list[int]] = [[]]  # ids of plain objects being walked (to cut their cycles), per code node
        self._counter = 0
        self.validated: dict[int, bool] = {}  # id(component) -> bool, remembered components checked in this pass
        self.top: list[Node] = []  # nodes referenced from outside any code (see :meth:`reached`)
        self._closures: dict[int, dict[int, Node]] = {}  # id(top node's object) -> {id(obj): node} of all it reaches

    def reached(self, roots: Iterable[Node]) -> list[Node]:
        """The nodes reachable from ``roots`` (nodes), each once.

        The closure of each root is computed once per walk and remembered (``roots`` are top-level
        nodes, fully walked when they are returned, so their closures no longer change): the stages
        of one plan share most of their code, and each asks for its own roots' closure.

        Args:
            roots (list[Node]): nodes of this walk.
        """
        out: dict[int, Node] = {}
        closures = self._closures
        for root in roots:
            closure = closures.get(id(root.obj))
            if closure is None:
                closure = closures[id(root.obj)] = self._closure_of(root)
            out.update(closure)
        return list(out.values())

    def _closure_of(self, root: Node) -> dict[int, Node]:
        """``{id(obj): node}`` of every node ``root`` reaches (itself included)."""
        out: dict[int, Node] = {}
        todo, nodes = [root], self.nodes
        while todo:
            node = todo.pop()
            key = id(node.obj)
            if key in out:
                continue
            out[key] = node
            todo.extend(nodes[id(c)] for c in node.children if id(c) in nodes)
        return out

    # -- values -----------------------------------------------------------------------------------------
    def canon(self, value: object) -> Form:
        """The canonical form of ``value`` (see :func:`~arlo_dag.identity.value_forms.canonical`).

        Raises:
            Unhashable: when part of it has no stable hash, or it is nested more than 200 levels deep.
        """
        self.depth += 1
        try:
            if self.depth > _MAX_DEPTH:
                raise Unhashable("value nested too deeply")
            return canonical(value, self)
        finally:
            self.depth -= 1

    def generic(self, value: object) -> Form:
        """The form of a value no registered handler knows: code by its node, an object with
        ``__arlo_hash__`` by what that returns, a pure-Python object by its class and state.

        Raises:
            Unhashable: for an object whose state lives outside Python.
        """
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
    def code(self, obj: object) -> Ref:
        """A reference to the node of a function, class, method or other callable (digested later).

        Raises:
            Unhashable: when the code reads a value that cannot be hashed.
        """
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
        return Ref(node)

    def _walk_node(self, obj: object) -> Node:
        """A new node for ``obj``, its form built (and its component digested once it is closed)."""
        key = id(obj)
        node = Node(obj, _name_of(obj), self._counter)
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

    def _close_component(self, root: Node) -> None:
        """Digest the component whose root is ``root`` (Tarjan) and remember its members' digests."""
        members: list[Node] = []
        while True:
            n = self._stack.pop()
            n.on_stack = False
            members.append(n)
            if n is root:
                break
        inside = {id(m) for m in members}
        if len(members) == 1 and not any(c is root.obj for c in root.children):
            root.digest = digest_of(root.form)
        else:
            local = sorted(((m.name, _dumps(m.form, inside), m) for m in members), key=lambda t: t[:2])
            whole = hashlib.sha256(json.dumps([[n, f] for n, f, _ in local]).encode()).hexdigest()
            for name, form, m in local:
                m.digest = hashlib.sha256(f"{whole}:{name}:{hashlib.sha256(form.encode()).hexdigest()}".encode()
                                          ).hexdigest()
        component = tuple(m.obj for m in members)
        entries: list[Remembered] = []
        for m in members:
            entry: dict[str, Any] | None = None
            if "lib" not in m.form:
                entry = {"digest": m.digest, "calls": sorted({_name_of(c) for c in m.children}),
                         "libs": sorted(m.libs), "module": getattr(m.obj, "__module__", None)}
                if m.dynamic:
                    entry["dynamic"] = m.dynamic
                if self.trace is not None:
                    self.trace[m.name] = entry
            entries.append(Remembered(m, entry, component))
        nodes = self.nodes
        checks = ComponentChecks(entries, lambda child: nodes[id(child)].digest)
        for e in entries:
            e.checks = checks
            REMEMBERED[id(e.obj)] = e

    def _remembered_holds(self, obj: object) -> bool:
        """True when the digest remembered for ``obj`` (if any) still holds; see :meth:`_still_valid`."""
        remembered: Remembered | None = REMEMBERED.get(id(obj))
        return remembered is not None and remembered.obj is obj and self._still_valid(remembered)

    def _still_valid(self, remembered: Remembered) -> bool:
        """True when ``remembered``, the component it was digested with, and all the code they reach
        still hold; the nodes of this walk are then filled from them.  Components form a DAG, so the
        check recurses over it without cycles."""
        component = remembered.component
        key = id(component)
        done = self.validated.get(key)
        if done is not None:
            return done
        checks = remembered.checks
        ok = checks is not None and checks.own_reads_hold(_content_digest) and self._children_hold(checks)
        self.validated[key] = ok
        if ok and checks is not None:
            for _, e in checks.members:
                self._adopt(e)
        return ok

    def _children_hold(self, checks: ComponentChecks) -> bool:
        """True when every code object a remembered component reaches outside itself still holds, with the
        digest the component was digested with."""
        holds = self._remembered_holds
        for child, digest in checks.children:
            if not holds(child) or REMEMBERED[id(child)].digest != digest:
                return False
        return True

    def _adopt(self, remembered: Remembered) -> None:
        """A node of this walk filled from a remembered digest that still holds."""
        key = id(remembered.obj)
        if key in self.nodes:
            return
        node = Node(remembered.obj, remembered.name, -1)
        node.on_stack = False
        node.digest, node.children, node.libs = remembered.digest, remembered.children, remembered.libs
        self.nodes[key] = node
        self.keep.append(remembered.obj)
        if self.trace is not None and remembered.trace is not None:
            self.trace[remembered.name] = remembered.trace

    def _read(self, node: Node, kind: str, holder: object, name: object, value: object) -> None:
        """Note on ``node`` that its form read ``value`` (and, for a mutable value, its fingerprint)."""
        node.reads.append((kind, holder, name, value))
        if not is_frozen(value):
            node.reads.append(("mutable", value, None, fingerprint_of(value, _content_digest)))
