"""Budget continuation: a longer run resumes where a shorter one stopped.

A block class declares the hyper-parameter that is its *budget* (how far it trains), e.g.::

    class ModelGenerationMushroomOfflineFQI(...):
        budget_params = ("n_iterations",)

Then, for a node of that block whose params hold the budget (an int):

- its **family key** is its cache key with the budget left out (the same code, other params,
  upstream keys, environment and seed: :func:`node_budget`); the plan keeps it in ``StageNode.budget``;
- the stage hands the engine its state at each evaluation point (after each FQI iteration, each
  epoch) through :func:`offer_point`; the engine stores each point as an ordinary store entry under
  ``point_key(family, value)`` (signed and checksummed like every entry) and indexes it with an empty
  marker ``<root>/points/<family[:2]>/<family>/<value>`` (``<value>.onward`` for an :func:`onward` point);
- on a miss, the engine looks for the largest stored point ``<= B`` of the node's family (``< B`` for
  an onward point) and gives it to the stage in its
  :class:`~arlo_dag.engine.stage_context.StageContext` (``context.resume_from``, a :class:`ResumePoint`;
  read it with :func:`resume_point`, or ``context.resume_point()``).  A stage asks for its context by
  declaring a ``context`` parameter: ``fn(params, data, env, seed, context=None)``.  It is not part of the key: **the stage's result must be the one a
  run from scratch with budget B gives** (bitwise), which is the stage's contract when its class
  declares a budget.  So a state stored at ``k`` must not depend on the budget of the run that stored it
  (no schedule spread over ``B``), and it must hold every random generator the rest of the run reads.

**A point holds what continuing needs, not the result.**  A stage offers the least state from which the
rest of its run is computed bitwise; each block's docstring says what that is.  When that state is
enough to go on from ``k`` but not to return the result at ``k`` (FQI's next regression targets, one
float per sample, instead of its fitted forest), the stage wraps it in :func:`onward`: such a point only
serves runs with a larger budget.  The result at a node's own budget is its ordinary output entry.  A
list of the state that only grows (an online run's evaluation points) is marked :func:`itemised`: each
item is written once, as its own entry, not again in every later point.  A type may say how it is
written in points (:func:`register_point_reducer`: MushroomRL's replay memory without its empty slots).

Stages stay pure: they only read their context's ``resume_from`` and hand their state to its
``checkpoint`` (what :func:`offer_point` does); the engine, not the stage, writes.  A point is serialised when offered (a
later mutation of the live state does not change it) and written in the background, beside the stage
(with the run's other entries, or on a writer of its own that :func:`finish` waits for when the run
writes synchronously, as a Dask task does), without fsync (``Store.put(durable=False)``: the rename into
place still protects against a killed process, and after an OS crash a point whose bytes never reached
the disk fails its checksum and reads as missing; a point is only ever a shortcut, and one that cannot
be written is left out like any entry).  A killed run leaves its points up to the last one committed,
and a rerun continues from there.  A forced node (``--recompute``) never resumes, but still offers its
points.

Which points are stored: by default, **a point whose write costs more than refitting it is skipped**.
The engine measures both: the stage's seconds since the last point it stored (what a later run refits
from that point if this one is missing) against this node's last serialisation time plus the store's
measured seconds per point write (a moving average per store, from the completed writes, for the
point's size).  Until a write has been measured, points are written (that is the measurement).  So a
cheap fit stores every few iterations and an expensive epoch stores each one.  With
``$ARLO_DAG_POINT_EVERY=k`` (the manual override) exactly the values that are multiples of ``k``, the
run's own budget, and the last point a stage offered before it stopped early (pruned, failed:
:func:`finish`) are stored; ``k = 1`` stores every point.  The points not written are counted, not
stored.  Fewer points take less store and fewer writes, and a later run refits a few more steps from
the nearest point below its budget; its result is the same (any point continues bitwise).

The record of a continued node says ``continued from n_iterations=15`` (``StageRecord.reason``) and
``--explain`` says which point a miss would continue from (:func:`explain_note`).

Setting ``$ARLO_DAG_NO_CONTINUATION=1`` turns the mechanism off (points neither stored nor read, only
counted by :func:`points_offered`: benchmarks compare with it); results and keys are the same either way.
"""

import os
import re
from typing import TYPE_CHECKING, Any, NamedTuple

from arlo_dag.core.errors import ArloValueError
from arlo_dag.engine.budget import node_budget
from arlo_dag.engine.point_index import (
    TALLY,
    Budget,
    Itemised,
    ItemRefs,
    Onward,
    ResumePoint,
    indexed_values,
    item_key,
    itemised,
    marker_path,
    onward,
    point_key,
    stored_values,
)
from arlo_dag.engine.point_sink import PointSink, decode_state, register_point_reducer
from arlo_dag.identity.input_fingerprints import check_inputs

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.dag import StageNode
    from arlo_dag.engine.stage_context import StageContext
    from arlo_dag.engine.writer import PendingWrites
    from arlo_dag.identity.observed import Recording

__all__ = ["Budget", "ResumePoint", "Onward", "onward", "Itemised", "itemised", "item_key", "node_budget", "point_key",
           "marker_path", "stored_values", "latest_point", "prepare", "Prepared", "resume_point", "offer_point",
           "point_wanted", "explain_note", "continued_from", "points_offered", "points_written",
           "register_point_reducer", "enabled", "DISABLE_ENV", "point_every", "finish", "POINT_EVERY_ENV"]

DISABLE_ENV = "ARLO_DAG_NO_CONTINUATION"
POINT_EVERY_ENV = "ARLO_DAG_POINT_EVERY"


_NOTE = re.compile(r"continued from (?P<name>\w+)=(?P<value>\d+)")


def enabled() -> bool:
    """False when ``$ARLO_DAG_NO_CONTINUATION`` is set to a true value (1, true, yes)."""
    return os.environ.get(DISABLE_ENV, "").strip().lower() not in ("1", "true", "yes")


def point_every() -> int | None:
    """The spacing of the stored points set by ``$ARLO_DAG_POINT_EVERY`` (an int >= 1), or None when it is
    unset: then the engine stores the points worth their write (see the module docstring).

    Raises:
        ArloValueError: the variable is set to something else than an int >= 1.
    """
    raw = os.environ.get(POINT_EVERY_ENV, "").strip()
    if not raw:
        return None
    if not raw.isdigit() or int(raw) < 1:
        raise ArloValueError(f"${POINT_EVERY_ENV} must be an integer >= 1 (store every k-th budget point), got "
                             f"{raw!r}.")
    return int(raw)


def _candidates(store: "Store", budget: Budget, limit: int | None = None) -> list[int]:
    """The indexed values a run of ``budget`` could resume from, largest first: ``<= limit`` (default: the
    budget's value), an onward point only below it."""
    limit = budget.value if limit is None else limit
    indexed = indexed_values(store, budget.family)
    return [v for v in sorted(indexed, reverse=True) if v < limit or (v == limit and not indexed[v])]


def latest_point(store: "Store", budget: Budget, limit: int | None = None) -> ResumePoint | None:
    """The :class:`ResumePoint` of the largest stored point ``<= limit`` of ``budget``'s family, or None.

    Points whose entry is gone or unreadable are passed over.

    Args:
        store (Store): the store.
        budget (Budget): the node's budget.
        limit (int, None): the largest value (default: the budget's value; an :func:`onward` point only
            ``< limit``).

    Returns:
        ResumePoint, None: the point, or None when there is none.
    """
    for value in _candidates(store, budget, limit):
        got = store.get(point_key(budget.family, value))
        if got is None:
            continue
        files, manifest = got
        observed = (manifest.get("meta") or {}).get("observed") or []
        if observed and check_inputs(observed) is not None:
            continue  # a file or variable the run that stored it read has changed since: not this point
        try:
            state = decode_state(files)
        except Exception:  # noqa: BLE001 - an entry whose state no longer unpickles (a class gone): try lower
            continue
        is_onward = isinstance(state, Onward)
        if is_onward:
            if value >= (budget.value if limit is None else limit):
                continue
            state = state.state
        state, items = _with_items(store, budget.family, state)
        if state is None:
            continue  # an item left the store: this point cannot be rebuilt
        return ResumePoint(value=value, state=state, onward=is_onward, items=items, observed=tuple(observed))
    return None


def _with_items(store: "Store", family: str, state: Any) -> tuple[Any, dict[str, int] | None]:
    """``(state, {name: length})`` with its itemised lists read back, or ``(None, None)`` when one item is
    missing or unreadable."""
    if not isinstance(state, dict) or not any(isinstance(v, ItemRefs) for v in state.values()):
        return state, {}
    state, counts = dict(state), {}
    for name, refs in list(state.items()):
        if not isinstance(refs, ItemRefs):
            continue
        items = []
        for index in range(refs.n):
            got = store.get(item_key(family, refs.name, index))
            if got is None:
                return None, None
            try:
                items.append(decode_state(got[0]))
            except Exception:  # noqa: BLE001 - an item that no longer unpickles
                return None, None
        state[name], counts[refs.name] = items, refs.n
    return state, counts


class Prepared(NamedTuple):
    """What :func:`prepare` gives a node about to run: the context's continuation members and the note.

    Attributes:
        checkpoint (PointSink, None): stores the points the stage offers.
        resume_from (ResumePoint, None): the point the stage resumes from.
        note (str): ``'continued from <name>=<value>'`` or ''.
    """

    checkpoint: PointSink | None = None
    resume_from: ResumePoint | None = None
    note: str = ""


def prepare(node: "StageNode", store: "Store | None", writes: "PendingWrites | None" = None,
            recording: "Recording | None" = None) -> Prepared:
    """The continuation of a node about to run: its checkpoint and the point it resumes from.

    The checkpoint (a :class:`PointSink`) stores the points the stage offers; when the store holds a point
    of the node's family at or below its budget and the node is not forced, the stage resumes from it.
    Nothing is prepared for a node without a budget, without a store, or with continuation turned off (the
    checkpoint then only counts the offers).

    Args:
        node (StageNode): the node.
        store (Store, None): the store (None: the node runs uncached).
        writes (PendingWrites, None): the run's writes, where the points go when they are written in the
            background (None, or synchronous writes: on a writer of the node's own, which :func:`finish`
            waits for).
        recording (Recording, None): the stage's recording of its run-time inputs: each point's entry keeps
            what had been read when it was written, a point whose inputs have changed since is passed
            over, and a run that continues from a point takes over its inputs (it will not read them
            again).

    Returns:
        Prepared: ``(checkpoint, resume_from, note)``; the note is ``'continued from <name>=<value>'`` or ''.
    """
    budget = node.budget
    if budget is None or store is None or node.key is None:
        return Prepared()
    sink = PointSink(node, store, writes, keep=enabled(), every=point_every())
    sink.recording = recording
    if node.force or not enabled():
        return Prepared(checkpoint=sink)
    found = latest_point(store, budget)
    sink.started()  # reading the point is not the stage's work
    if found is None:
        return Prepared(checkpoint=sink)
    if recording is not None:
        recording.seed_inputs.extend(found.observed)
    sink.resumed(found)
    return Prepared(checkpoint=sink, resume_from=found, note=f"continued from {budget.name}={found.value}")


def finish(context: "StageContext | None") -> None:
    """After a stage whose continuation :func:`prepare` made returned or raised: write the last point it
    offered when the spacing held it back (a pruned or failed run keeps the state it reached), and wait
    for the node's own point writer when it has one (a synchronous run: its points are committed when the
    node's output is).

    Args:
        context (StageContext, None): the stage's context (nothing happens without a checkpoint).
    """
    if context is not None and context.checkpoint is not None:
        context.checkpoint.finish()


def resume_point(context: "StageContext | None") -> ResumePoint | None:
    """The :class:`ResumePoint` a stage resumes from, or None (start from scratch).

    Args:
        context (StageContext, None): the stage's context (None: a stage called outside a run).

    Returns:
        ResumePoint, None: ``context.resume_point()``.
    """
    return None if context is None else context.resume_point()


def point_wanted(context: "StageContext | None", value: int) -> bool:
    """Whether the engine would store a point offered at ``value`` now (see
    :meth:`~arlo_dag.engine.stage_context.StageContext.point_wanted`).

    Args:
        context (StageContext, None): the stage's context (None: False).
        value (int): the budget value.

    Returns:
        bool: a point offered at ``value`` now would be serialised.
    """
    return context is not None and context.point_wanted(value)


def offer_point(context: "StageContext | None", value: int, state: Any) -> None:
    """Hand the engine the stage's ``state`` at budget ``value`` (a no-op without a context or a checkpoint).

    The state is serialised at once; it must be what :func:`resume_point` gives back to continue from
    ``value``.

    Args:
        context (StageContext, None): the stage's context.
        value (int): the budget value the state is at.
        state: the state (see :meth:`~arlo_dag.engine.stage_context.StageContext.offer_point`).
    """
    if context is not None:
        context.offer_point(value, state)


def explain_note(node: "StageNode", store: "Store | None") -> str:
    """What ``--explain`` says of a miss that would continue: ``'would continue from n_iterations=15'``.

    Args:
        node (StageNode): the node.
        store (Store, None): the store.

    Returns:
        str: the note, or '' when the node would not continue.
    """
    budget = node.budget
    if budget is None or store is None or node.key is None or node.force or not enabled():
        return ""
    for value in _candidates(store, budget):
        if store.contains(point_key(budget.family, value)):
            return f"would continue from {budget.name}={value} (a stored point of its budget family)"
    return ""


def points_offered(label_part: str | None = None) -> int:
    """How many budget points the stages of this process offered (one per FQI iteration or online epoch
    run, stored or not): what benchmarks count as the work done.

    Args:
        label_part (str, None): count only the nodes whose label holds it (e.g. ``'/train'``: an online
            block's training node, not its evaluation node); None: every node.

    Returns:
        int: the count.
    """
    if label_part is None:
        return int(TALLY["offered"])
    return sum(int(n) for label, n in TALLY["by_label"].items() if label_part in label)


def points_written() -> int:
    """How many budget points this process has written to a store (committed and indexed)."""
    return int(TALLY["written"])


def continued_from(record: Any) -> int | None:
    """The budget value a :class:`~arlo_dag.engine.node_run.StageRecord` continued from.

    Args:
        record (StageRecord): the record.

    Returns:
        int, None: the value (None: it did not continue).
    """
    match = _NOTE.search(getattr(record, "reason", "") or "")
    return None if match is None else int(match["value"])
