"""Digests remembered across walks, and the test of whether one still holds (see :mod:`arlo_dag.identity.code_walk`).

A remembered digest keeps every read it was built from: ``("item", mapping, key, value)`` (a
global, a class member, ``sys.modules``), ``("attr", obj, name, value)`` (a function's code,
defaults, closure cell), ``("keys", cls, None, names)`` (a class's member names) and, for a read
value that can change in place, ``("mutable", value, None, fingerprint)`` — its shape (elements by
identity) or, past 2,000 elements, its content digest.  It holds while every read gives the same
object again and every mutable value has the same fingerprint.
"""

import functools
import hashlib
import types
from collections.abc import Callable
from typing import Any, TypeAlias, cast

import numpy as np

from arlo_dag.core.session import current_session
from arlo_dag.identity.code_identity import MemoDict
from arlo_dag.identity.code_nodes import Node, Read
from arlo_dag.identity.value_forms import instance_state

__all__ = ["ABSENT", "CODE_TYPES", "REMEMBERED", "Remembered", "ComponentChecks", "is_frozen", "fingerprint_of",
           "read_still_gives", "Read"]

#: ``content_digest(value)``: the digest of a value's content, None when it cannot be hashed.
ContentDigest: TypeAlias = Callable[[object], "str | None"]

#: What a read gives when the name is missing (never a value of the program).
ABSENT = object()
#: The types of code objects (walked as code; they never change in place).
CODE_TYPES: tuple[type, ...] = (type, types.FunctionType, types.BuiltinFunctionType, types.MethodType, types.BuiltinMethodType,
              types.MethodWrapperType, types.WrapperDescriptorType, types.MethodDescriptorType,
              types.ClassMethodDescriptorType, staticmethod, classmethod, property, functools._lru_cache_wrapper,
              np.ufunc)
FROZEN_TYPES: tuple[type, ...] = (type(None), bool, int, float, complex, str, bytes, type(Ellipsis), types.CodeType, np.dtype,
                 types.MemberDescriptorType, types.GetSetDescriptorType, types.ModuleType, MemoDict)


def is_frozen(value: object) -> bool:
    """True for values that cannot change in place (code is checked through its own reads).

    Args:
        value: any value; a tuple or frozenset is frozen when all its elements are.
    """
    if isinstance(value, FROZEN_TYPES) or value is ABSENT or isinstance(value, CODE_TYPES):
        return True
    if type(value) in (tuple, frozenset):
        return all(is_frozen(v) for v in cast("tuple[object, ...] | frozenset[object]", value))
    return False


class _TooBig(Exception):
    """A value is too big to be remembered by its shape."""


_SCALARS = frozenset({bool, int, float, str, bytes, type(None)})
_CONTENT_LIBRARIES = frozenset({"torch", "pandas"})


def _shape(value: object, budget: list[int] | None = None) -> object:
    """What a mutable value holds, element by element (by identity), to tell later if it changed.

    Args:
        value: the value.
        budget (list[int], None): how many elements may still be read (shared down the recursion);
            None starts at 2,000.

    Raises:
        _TooBig: past 2,000 elements, or a torch or pandas value (the caller then keeps a content
            digest instead).
    """
    budget = budget if budget is not None else [2000]
    budget[0] -= 1
    if budget[0] < 0:
        raise _TooBig
    if type(value) in _SCALARS:  # the common leaves, frozen: the same answer as below, sooner
        return value
    if type(value).__module__.partition(".")[0] in _CONTENT_LIBRARIES:
        raise _TooBig  # a tensor or a frame changes in place where no identity shows it: keep its content digest
    if is_frozen(value):
        return value if isinstance(value, (bool, int, float, str, bytes, type(None))) else ("id", id(value))
    if isinstance(value, dict):
        return ("dict", type(value), tuple((k if type(k) in _SCALARS or is_frozen(k) else id(k), _shape(v, budget))
                                           for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return ("seq", type(value), tuple(_shape(v, budget) for v in value))
    if isinstance(value, (set, frozenset)):
        return ("set", type(value), frozenset(v if is_frozen(v) else id(v) for v in value))
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            return ("objarray", value.shape, tuple(_shape(v, budget) for v in value.ravel().tolist()))
        return ("array", value.dtype.str, value.shape, hashlib.sha256(np.ascontiguousarray(value).tobytes()).digest())
    if getattr(value, "__dict__", None) is not None or hasattr(type(value), "__slots__"):
        return ("object", type(value), _shape(instance_state(value), budget))
    return ("opaque", id(value))  # a C object: the walk itself decides whether it is hashable


def fingerprint_of(value: object, content_digest: ContentDigest) -> tuple[str, object]:
    """How a read mutable value is remembered: its shape, or for a big one ``content_digest(value)``
    (None when it cannot be hashed: then the digest never holds again).

    Args:
        value: the value read.
        content_digest (callable): ``content_digest(value) -> str or None``.

    Returns:
        tuple: ``('shape', shape)``, ``('content', digest)`` or ``('never', None)``.
    """
    try:
        return ("shape", _shape(value))
    except _TooBig:
        digest = content_digest(value)
        return ("content", digest) if digest is not None else ("never", None)


class Remembered:
    """A digest remembered across walks, with the reads it came from.

    ``checks`` (a :class:`ComponentChecks`, shared by the members of one component) is set once the
    whole component is remembered.

    Args:
        node (Node): the walk's node, digested.
        trace (dict, None): what ``--explain`` shows of it (None for library code).
        component (tuple): the objects digested together with it.
    """

    __slots__ = ("obj", "digest", "name", "reads", "children", "libs", "trace", "component", "checks")

    def __init__(self, node: Node, trace: dict[str, Any] | None, component: tuple[object, ...]) -> None:
        self.obj: object = node.obj
        self.digest: str | None = node.digest
        self.name: str = node.name
        self.reads: list[Read] = node.reads
        self.children: list[object] = node.children
        self.libs: set[str] = node.libs
        self.trace = trace
        self.component = component  # the objects digested together with this one (a tuple shared by them)
        self.checks: ComponentChecks | None = None


class ComponentChecks:
    """Everything that must still hold for a remembered component, flattened once when it is remembered
    (so that re-checking an unchanged component is a few tight loops of identity tests).

    Attributes:
        members (tuple): ``(id(obj), Remembered)`` of each member: each must still be what
            ``REMEMBERED`` holds for its object.
        items / attrs (tuple): ``(holder, name, value)`` of the "item" / "attr" reads.
        keys (tuple): ``(cls, names)`` of the "keys" reads.
        mutables (tuple): ``(value, fingerprint)`` of the "mutable" reads.
        children (tuple): ``(obj, digest)`` of each code object outside the component that its members
            reach, with the digest the component was digested with: a child digested again since (by a
            walk that reached it first, after a read of it changed) must still give that digest, or the
            component's own digests embed a stale one.

    Args:
        entries (list[Remembered]): the component's members.
        digest_of_child (callable): ``digest_of_child(obj) -> digest`` of a code object the walk digested.
    """

    __slots__ = ("members", "items", "attrs", "keys", "mutables", "children")

    def __init__(self, entries: list[Remembered], digest_of_child: Callable[[object], "str | None"]) -> None:
        inside = {id(e.obj) for e in entries}
        self.members: tuple[tuple[int, Remembered], ...] = tuple((id(e.obj), e) for e in entries)
        items: list[tuple[Any, Any, Any]] = []
        attrs: list[tuple[Any, str, Any]] = []
        keys: list[tuple[Any, Any]] = []
        mutables: list[tuple[Any, Any]] = []
        for e in entries:
            for kind, holder, name, value in e.reads:
                if kind == "item":
                    items.append((holder, name, value))
                elif kind == "attr":
                    attrs.append((holder, name, value))
                elif kind == "keys":
                    keys.append((holder, value))
                else:
                    mutables.append((holder, value))
        self.items, self.attrs, self.keys, self.mutables = tuple(items), tuple(attrs), tuple(keys), tuple(mutables)
        seen, children = set(inside), []
        for e in entries:
            for child in e.children:
                if id(child) not in seen:
                    seen.add(id(child))
                    children.append((child, digest_of_child(child)))
        self.children = tuple(children)

    def own_reads_hold(self, content_digest: ContentDigest) -> bool:
        """True when every member is still the remembered one and every read still gives what it gave
        (the same test as :func:`read_still_gives` on each read); the children are the caller's.

        Args:
            content_digest (callable): see :func:`fingerprint_of`.
        """
        get = REMEMBERED.get
        for oid, entry in self.members:
            if get(oid) is not entry:
                return False
        for holder, name, value in self.items:
            if holder.get(name, ABSENT) is not value:
                return False
        for holder, name, value in self.attrs:
            if getattr(holder, name, ABSENT) is not value:
                return False
        for holder, names in self.keys:
            if tuple(holder.__dict__) != names:
                return False
        for holder, fingerprint in self.mutables:
            if fingerprint[0] == "never" or fingerprint_of(holder, content_digest) != fingerprint:
                return False
        return True


def read_still_gives(read: Read, content_digest: ContentDigest) -> bool:
    """True when ``read`` (see the module docstring) still gives what it gave.

    Args:
        read (tuple): ``(kind, holder, name, value)``.
        content_digest (callable): see :func:`fingerprint_of`.
    """
    kind, holder, name, value = read
    if kind == "item":
        return holder.get(name, ABSENT) is value
    if kind == "attr":
        return getattr(holder, name, ABSENT) is value
    if kind == "keys":
        return bool(tuple(holder.__dict__) == value)
    return bool(value[0] != "never" and fingerprint_of(holder, content_digest) == value)  # "mutable": holder is the value


REMEMBERED = current_session().memo("identity.code_memo.remembered")  # id(code object) -> Remembered
