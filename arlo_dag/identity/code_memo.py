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

import numpy as np

from arlo_dag.core.session import current_session
from arlo_dag.identity.code_identity import MemoDict
from arlo_dag.identity.value_forms import instance_state

__all__ = ["ABSENT", "CODE_TYPES", "REMEMBERED", "Remembered", "ComponentChecks", "is_frozen", "fingerprint_of",
           "read_still_gives"]

ABSENT = object()
CODE_TYPES = (type, types.FunctionType, types.BuiltinFunctionType, types.MethodType, types.BuiltinMethodType,
              types.MethodWrapperType, types.WrapperDescriptorType, types.MethodDescriptorType,
              types.ClassMethodDescriptorType, staticmethod, classmethod, property, functools._lru_cache_wrapper,
              np.ufunc)
FROZEN_TYPES = (type(None), bool, int, float, complex, str, bytes, type(Ellipsis), types.CodeType, np.dtype,
                 types.MemberDescriptorType, types.GetSetDescriptorType, types.ModuleType, MemoDict)


def is_frozen(value):
    """True for values that cannot change in place (code is checked through its own reads)."""
    if isinstance(value, FROZEN_TYPES) or value is ABSENT or isinstance(value, CODE_TYPES):
        return True
    if type(value) in (tuple, frozenset):
        return all(is_frozen(v) for v in value)
    return False


class _TooBig(Exception):
    pass


_SCALARS = frozenset({bool, int, float, str, bytes, type(None)})
_CONTENT_LIBRARIES = frozenset({"torch", "pandas"})


def _shape(value, budget=None):
    """What a mutable value holds, element by element (by identity), to tell later if it changed.

    Raises:
        _TooBig: past 2,000 elements (the caller then keeps a content digest instead).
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


def fingerprint_of(value, content_digest):
    """How a read mutable value is remembered: its shape, or for a big one ``content_digest(value)``
    (None when it cannot be hashed: then the digest never holds again)."""
    try:
        return ("shape", _shape(value))
    except _TooBig:
        digest = content_digest(value)
        return ("content", digest) if digest is not None else ("never", None)


class Remembered:
    """A digest remembered across walks, with the reads it came from.

    ``checks`` (a :class:`ComponentChecks`, shared by the members of one component) is set once the
    whole component is remembered.
    """

    __slots__ = ("obj", "digest", "name", "reads", "children", "libs", "trace", "component", "checks")

    def __init__(self, node, trace, component):
        self.obj, self.digest, self.name = node.obj, node.digest, node.name
        self.reads, self.children, self.libs, self.trace = node.reads, node.children, node.libs, trace
        self.component = component  # the objects digested together with this one (a tuple shared by them)
        self.checks = None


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
    """

    __slots__ = ("members", "items", "attrs", "keys", "mutables", "children")

    def __init__(self, entries, digest_of_child):
        inside = {id(e.obj) for e in entries}
        self.members = tuple((id(e.obj), e) for e in entries)
        items, attrs, keys, mutables = [], [], [], []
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

    def own_reads_hold(self, content_digest):
        """True when every member is still the remembered one and every read still gives what it gave
        (the same test as :func:`read_still_gives` on each read); the children are the caller's."""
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


def read_still_gives(read, content_digest):
    """True when ``read`` (see the module docstring) still gives what it gave."""
    kind, holder, name, value = read
    if kind == "item":
        return holder.get(name, ABSENT) is value
    if kind == "attr":
        return getattr(holder, name, ABSENT) is value
    if kind == "keys":
        return tuple(holder.__dict__) == value
    return value[0] != "never" and fingerprint_of(holder, content_digest) == value  # "mutable": holder is the value


REMEMBERED = current_session().memo("identity.code_memo.remembered")  # id(code object) -> _Remembered
