"""Budget points in the store: what a point is (its dataclasses), its key and its index marker.

The point of a budget family at ``value`` is an ordinary store entry under :func:`point_key`; an empty
marker ``<root>/points/<family[:2]>/<family>/<value>`` (``<value>.onward`` for an :func:`onward` point)
indexes it, so the values a family holds are listed without reading any entry.  An :func:`itemised`
list's items are entries of their own, under :func:`item_key`.  What reads and writes points is in
:mod:`arlo_dag.engine.continuation` (the engine's side) and :mod:`arlo_dag.engine.point_sink` (the writes).
"""

import os
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from arlo_dag.core.session import current_session
from arlo_dag.identity.hashing import hash_value

__all__ = ["Budget", "ResumePoint", "Onward", "onward", "Itemised", "itemised", "item_key", "point_key",
           "marker_path", "stored_values", "indexed_values", "STATE_FILE", "STATE_BASE", "TALLY"]

STATE_BASE = "state"  # the base name of a point's files: state.json or state.pkl, state.npz...
STATE_FILE = "state.pkl"  # the one file of a point's entry in older versions (a whole pickle)
_ONWARD = ".onward"  # the suffix of an onward point's index marker
# process state (what benchmarks count), never part of a key
TALLY = current_session().memo("engine.point_index.tally", kind="state", offered=0, by_label={}, written=0)


@dataclass(frozen=True)
class Budget:
    """A node's budget: the param's name, this node's value and the checkpoint family's key."""

    name: str
    value: int
    family: str


@dataclass(frozen=True)
class ResumePoint:
    """What a stage resumes from: the budget ``value`` reached and the ``state`` it offered there
    (``onward``: the state was offered through :func:`onward`; then ``value`` is below the node's budget)."""

    value: int
    state: object
    onward: bool = False
    items: object = None  # {name: length} of its itemised lists (what the resumed run need not write again)
    observed: "tuple[Any, ...]" = ()  # the run-time inputs the run that stored it had read (they still hold)


@dataclass(frozen=True)
class Onward:
    """A point's state that continues a run past its value but does not hold the result at it (see
    :func:`onward`)."""

    state: object


@dataclass(frozen=True)
class Itemised:
    """A list in a point's state that only grows from one point to the next (see :func:`itemised`)."""

    items: "list[Any]"  # a string: the hasher reads a dataclass's field types


@dataclass(frozen=True)
class ItemRefs:
    """What a point's state holds in place of an :class:`Itemised` list: its name and length."""

    name: str
    n: int


def itemised(items: Iterable[Any]) -> Itemised:
    """Mark a list of an offered dict state (a value of its top level) as one that only grows by appending:
    each item is written once, as its own entry, and a point holds only how many there are.

    ``offer_point(context, k, {"run": run, "points": itemised(points)})``: without it the point at ``k``
    would hold every item again (the online loop's evaluation points: ``k`` policies at epoch ``k``, so the
    points of a run would grow as ``k**2``).  :func:`resume_point` gives the list back (a point whose items
    are not all in the store is passed over).  Items must not change once offered.
    """
    return Itemised(list(items))


def item_key(family: str, name: str, index: int) -> str:
    """The store key of item ``index`` of the :func:`itemised` list ``name`` of ``family``'s points."""
    return str(hash_value({"budget_item": family, "name": name, "index": int(index)}))


def onward(state: Any) -> Onward:
    """Mark an offered ``state`` as enough to continue past its value but not to return the result at it.

    ``offer_point(context, k, onward(state))``: the point at ``k`` is then only given to runs whose budget is
    larger than ``k`` (:func:`resume_point` returns ``state`` itself).  FQI offers its next regression
    targets this way instead of the forest it fitted at ``k``.
    """
    return Onward(state)


def point_key(family: str, value: int) -> str:
    """The store key of the point at ``value`` of ``family``."""
    return str(hash_value({"budget_point": family, "value": int(value)}))


def _index_dir(store: Any, family: str) -> str:
    return str(store.aux_path("points", family[:2], family))


def _marker_name(value: int, is_onward: bool) -> str:
    return f"{int(value)}{_ONWARD if is_onward else ''}"


def indexed_values(store: Any, family: str) -> dict[int, bool]:
    """``{value: onward}`` of the points indexed for ``family`` (a value indexed both ways counts as whole)."""
    path = _index_dir(store, family)
    try:
        if store.is_local:
            names = os.listdir(path)
        else:
            store.fs.invalidate_cache(path)
            names = [p.rstrip("/").rsplit("/", 1)[-1] for p in store.fs.ls(path, detail=False)]
    except (FileNotFoundError, NotADirectoryError, OSError):
        return {}
    out: dict[int, bool] = {}
    for name in names:
        base = name[: -len(_ONWARD)] if name.endswith(_ONWARD) else name
        if base.isdigit():
            out[int(base)] = out.get(int(base), True) and name.endswith(_ONWARD)
    return out


def marker_path(store: Any, meta: Any) -> str | None:
    """The index marker of the point whose entry's manifest ``meta['continuation']`` is ``meta`` (what an
    eviction removes with the entry), or None for an entry that has no marker (an :func:`itemised` item)."""
    if not isinstance(meta, dict) or not isinstance(meta.get("family"), str) or meta.get("value") is None:
        return None
    family = meta["family"]
    return f"{_index_dir(store, family)}/{_marker_name(meta['value'], bool(meta.get('onward')))}"


def stored_values(store: Any, family: str) -> list[int]:
    """The budget values indexed for ``family`` (sorted; an entry may still have left the store)."""
    return sorted(indexed_values(store, family))
