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
  an onward point) and gives it to the stage as ``params['block_resume_from']`` (a :class:`ResumePoint`;
  read it with :func:`resume_point`).  It is not part of the key: **the stage's result must be the one a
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

Stages stay pure: they only read ``block_resume_from`` and call ``block_checkpoint`` (what
:func:`offer_point` does); the engine, not the stage, writes.  A point is serialised when offered (a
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

import numbers
import os
import re

from arlo_dag.core.errors import ArloTypeError, ArloValueError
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
from arlo_dag.identity.hashing import hash_value
from arlo_dag.identity.input_fingerprints import check_inputs

__all__ = ["Budget", "ResumePoint", "Onward", "onward", "Itemised", "itemised", "item_key", "node_budget", "point_key",
           "marker_path", "stored_values", "latest_point", "prepare", "resume_point", "offer_point", "point_wanted",
           "explain_note", "continued_from", "points_offered", "points_written", "register_point_reducer", "enabled", "RESUME_PARAM",
           "CHECKPOINT_PARAM", "DISABLE_ENV", "point_every", "finish", "POINT_EVERY_ENV"]

RESUME_PARAM = "block_resume_from"
CHECKPOINT_PARAM = "block_checkpoint"
DISABLE_ENV = "ARLO_DAG_NO_CONTINUATION"
POINT_EVERY_ENV = "ARLO_DAG_POINT_EVERY"


_NOTE = re.compile(r"continued from (?P<name>\w+)=(?P<value>\d+)")


def enabled():
    """False when ``$ARLO_DAG_NO_CONTINUATION`` is set to a true value (1, true, yes)."""
    return os.environ.get(DISABLE_ENV, "").strip().lower() not in ("1", "true", "yes")


def point_every():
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


def _declared(owner_cls):
    names = getattr(owner_cls, "budget_params", ())
    if isinstance(names, str) or not isinstance(names, (tuple, list)) or not all(isinstance(n, str) for n in names):
        raise ArloTypeError(f"{owner_cls.__qualname__}.budget_params must be a tuple of hyper-parameter names, got "
                            f"{names!r:.80}.")
    if len(names) > 1:
        raise ArloTypeError(f"{owner_cls.__qualname__}.budget_params names {list(names)}: a block has one budget "
                            "(the counter its points are ordered by); the others belong in the family key.")
    return tuple(names)


def node_budget(owner_cls, params, key_parts, upstream_budget=None):
    """The :class:`Budget` of a node whose class declares ``budget_params``, or None.

    A node has a budget when its params hold the declared one (a plain int >= 0), or when it does not
    but its upstream has that budget (the evaluation node of an online block follows its training
    node: it has the training's budget value).  In the family key an upstream with the same budget
    (name and value) is represented by its family: the upstream's output at any budget is a function
    of its family and that budget, so the node's points at ``k`` are too.

    Args:
        owner_cls (type): the class named in the node's identity.
        params (dict): the node's params.
        key_parts (dict): the node's key digests (``{}`` when it has no key: no budget then).
        upstream_budget (Budget, None): the budget of the node's upstream, if any.

    Raises:
        ArloTypeError: ``budget_params`` is not a tuple of at most one name.
    """
    names = _declared(owner_cls)
    if not names or not key_parts:
        return None
    name = names[0]
    follows = upstream_budget is not None and upstream_budget.name == name
    if name in params:
        value = params[name]
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
            return None
    elif follows:
        value = upstream_budget.value
    else:
        return None
    family_parts = {k: key_parts.get(k) for k in ("code", "upstream", "env", "seed", "python")}
    family_parts["params"] = {k: v for k, v in (key_parts.get("params") or {}).items() if k != name}
    if follows and upstream_budget.value == int(value) and family_parts["upstream"]:
        family_parts["upstream"] = [{"family": upstream_budget.family}, *family_parts["upstream"][1:]]
    return Budget(name=name, value=int(value), family=hash_value({"budget_family": name, **family_parts}))


def _candidates(store, budget, limit=None):
    """The indexed values a run of ``budget`` could resume from, largest first: ``<= limit`` (default: the
    budget's value), an onward point only below it."""
    limit = budget.value if limit is None else limit
    indexed = indexed_values(store, budget.family)
    return [v for v in sorted(indexed, reverse=True) if v < limit or (v == limit and not indexed[v])]


def latest_point(store, budget, limit=None):
    """The :class:`ResumePoint` of the largest stored point ``<= limit`` (default: the budget's value; an
    :func:`onward` point only ``< limit``) of ``budget``'s family, or None.  Points whose entry is gone or
    unreadable are passed over."""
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


def _with_items(store, family, state):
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


def prepare(node, store, params, writes=None, recording=None):
    """Give a node about to run its continuation params; return the record's note ('' when none).

    Adds ``params['block_checkpoint']`` (stores the points the stage offers) and, when the store holds
    a point of the node's family at or below its budget and the node is not forced,
    ``params['block_resume_from']`` (a :class:`ResumePoint`).  Nothing happens for a node without a
    budget, without a store, or with continuation turned off.

    Args:
        node (StageNode), store (Store, None), params (dict: the copy the stage gets, changed in place),
        writes (PendingWrites, None): the run's writes, where the points go when they are written in the
            background (None, or synchronous writes: on a writer of the node's own, which :func:`finish`
            waits for).
        recording (Recording, None): the stage's recording of its run-time inputs: each point's entry keeps
            what had been read when it was written, a point whose inputs have changed since is passed
            over, and a run that continues from a point takes over its inputs (it will not read them
            again).

    Returns:
        str: ``'continued from <name>=<value>'`` or ''.
    """
    budget = getattr(node, "budget", None)
    if budget is None or store is None or node.key is None:
        return ""
    sink = params[CHECKPOINT_PARAM] = PointSink(node, store, writes, keep=enabled(), every=point_every())
    sink.recording = recording
    if node.force or not enabled():
        return ""
    found = latest_point(store, budget)
    sink.started()  # reading the point is not the stage's work
    if found is None:
        return ""
    if recording is not None:
        recording.seed_inputs.extend(found.observed)
    sink.resumed(found)
    params[RESUME_PARAM] = found
    return f"continued from {budget.name}={found.value}"


def finish(params):
    """After the stage of a node :func:`prepare` gave params to returned or raised: write the last point
    it offered when the spacing held it back (a pruned or failed run keeps the state it reached), and wait
    for the node's own point writer when it has one (a synchronous run: its points are committed when the
    node's output is)."""
    sink = params.get(CHECKPOINT_PARAM)
    if sink is not None:
        sink.finish()


def resume_point(params):
    """The :class:`ResumePoint` a stage resumes from, or None (start from scratch)."""
    return params.get(RESUME_PARAM)


def point_wanted(params, value):
    """Whether the engine would store a point offered at ``value`` now (False without a store, with
    continuation turned off, when the store holds it already or when it is not worth its write).  A stage
    may ask before building a state that only the point needs (FQI's targets after its last iteration),
    and then offer ``None`` instead: the offer is still counted."""
    sink = params.get(CHECKPOINT_PARAM)
    return sink is not None and sink.wants(value)


def offer_point(params, value, state):
    """Hand the engine the stage's ``state`` at budget ``value`` (a no-op without a store).  The state
    is serialised at once; it must be what :func:`resume_point` gives back to continue from ``value``."""
    sink = params.get(CHECKPOINT_PARAM)
    if sink is not None:
        sink(value, state)


def explain_note(node, store):
    """What ``--explain`` says of a miss that would continue: ``'would continue from n_iterations=15'``."""
    budget = getattr(node, "budget", None)
    if budget is None or store is None or node.key is None or node.force or not enabled():
        return ""
    for value in _candidates(store, budget):
        if store.contains(point_key(budget.family, value)):
            return f"would continue from {budget.name}={value} (a stored point of its budget family)"
    return ""


def points_offered(label_part=None):
    """How many budget points the stages of this process offered (one per FQI iteration or online epoch
    run, stored or not): what benchmarks count as the work done.

    Args:
        label_part (str, None): count only the nodes whose label holds it (e.g. ``'/train'``: an online
            block's training node, not its evaluation node); None: every node.
    """
    if label_part is None:
        return TALLY["offered"]
    return sum(n for label, n in TALLY["by_label"].items() if label_part in label)


def points_written():
    """How many budget points this process has written to a store (committed and indexed)."""
    return TALLY["written"]


def continued_from(record):
    """The budget value a :class:`StageRecord` continued from (None: it did not continue)."""
    match = _NOTE.search(getattr(record, "reason", "") or "")
    return None if match is None else int(match["value"])
