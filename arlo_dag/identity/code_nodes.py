"""The pieces the hasher's walk is made of: its nodes, the references to them inside forms, the reads a
digest is built from, and the face the walk shows to the value handlers (see :mod:`arlo_dag.identity.code_walk`).

They live here, below the walk, the value forms and the memo of digests, so that each of those can name
them without importing the others.
"""

from collections.abc import Iterable
from typing import Any, Protocol, TypeAlias

__all__ = ["Form", "Read", "Node", "Ref", "WalkLike"]

#: A canonical form: plain JSON-able data (None, bool, str, lists, dicts with str keys), in which code
#: appears as :class:`Ref` references to the walk's nodes (digested when the form is dumped).
Form: TypeAlias = Any
#: One read a digest was built from: ``(kind, holder, name, value)`` (see :mod:`arlo_dag.identity.code_memo`).
Read: TypeAlias = tuple[str, Any, Any, Any]


class Node:
    """One code object of a walk: its form (with references to other nodes) and, once known, its digest."""

    __slots__ = ("obj", "name", "form", "digest", "index", "low", "on_stack", "reads", "children", "libs", "dynamic")

    def __init__(self, obj: object, name: str, index: int) -> None:
        self.obj, self.name, self.index, self.low = obj, name, index, index
        self.form: Form = None
        self.digest: str | None = None
        self.on_stack = True
        self.reads: list[Read] = []
        self.children: list[object] = []
        self.libs: set[str] = set()
        self.dynamic: list[dict[str, Any]] = []  # the run-time lookups its code makes and what the walk did about each


class Ref:
    """A reference, inside a form, to a node whose digest may not be known yet."""

    __slots__ = ("node",)

    def __init__(self, node: Node) -> None:
        self.node = node

    @property
    def name(self) -> str:
        """The referenced node's name (``module.qualname``)."""
        return self.node.name


class WalkLike(Protocol):
    """What the value handlers use of a walk (:class:`~arlo_dag.identity.code_walk.Walk`)."""

    def canon(self, value: object) -> Form:
        """The canonical form of ``value``."""

    def generic(self, value: object) -> Form:
        """The form of a value no registered handler knows."""

    def code(self, obj: object) -> Ref:
        """A reference to the node of a piece of code."""

    def module(self, mod: Any, names: Iterable[str], node: "Node | None" = None,
               seen: tuple[str, ...] = ()) -> Form:
        """A module by what the code reads of it (a library by its distribution)."""
