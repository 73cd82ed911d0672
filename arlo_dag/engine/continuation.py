"""Budget continuation (issue 14): a longer run resumes where a shorter one stopped.

A block class declares the hyper-parameter that is its *budget* (how far it trains), e.g.::

    class ModelGenerationMushroomOfflineFQI(...):
        budget_params = ("n_iterations",)

Then, for a node of that block whose params hold the budget (an int):

- its **family key** is its cache key with the budget left out (the same code, other params,
  upstream keys, environment and seed: :func:`node_budget`); the plan keeps it in ``StageNode.budget``;
- the stage hands the engine its state at each evaluation point (after each FQI iteration, each
  epoch) through :func:`offer_point`; the engine stores each point as an ordinary store entry under
  ``point_key(family, value)`` (signed and checksummed like every entry) and indexes it with an empty
  marker ``<root>/points/<family[:2]>/<family>/<value>``;
- on a miss, the engine looks for the largest stored point ``<= B`` of the node's family and gives it
  to the stage as ``params['block_resume_from']`` (a :class:`ResumePoint`; read it with
  :func:`resume_point`).  It is not part of the key: **the stage's result must be the one a run from
  scratch with budget B gives** (bitwise), which is the stage's contract when its class declares a
  budget.  So a state stored at ``k`` must not depend on the budget of the run that stored it
  (no schedule spread over ``B``), and it must hold every random generator the rest of the run reads.

Stages stay pure: they only read ``block_resume_from`` and call ``block_checkpoint`` (what
:func:`offer_point` does); the engine, not the stage, writes.  A point is serialised when offered (a
later mutation of the live state does not change it) and written in the background with the run's
other entries, without fsync (``Store.put(durable=False)``: the rename into place still protects
against a killed process, and after an OS crash a point whose bytes never reached the disk fails its
checksum and reads as missing; a point is only ever a shortcut).  A killed run leaves its points up to
the last one committed, and a rerun continues from there.  A forced node (``--recompute``) never
resumes, but still offers its points.

Which points are stored: with ``$ARLO_DAG_POINT_EVERY=k`` (default 1: every point) only the values
that are multiples of ``k``, the run's own budget, and the last point a stage offered before it stopped
early (pruned, failed: :func:`finish`); the others are counted, not written.  Fewer points take less
store and fewer writes, and a later run refits up to ``k - 1`` more steps from the nearest point below
its budget; its result is the same (any point continues bitwise).

The record of a continued node says ``continued from n_iterations=15`` (``StageRecord.reason``) and
``--explain`` says which point a miss would continue from (:func:`explain_note`).

Setting ``$ARLO_DAG_NO_CONTINUATION=1`` turns the mechanism off (points neither stored nor read, only
counted by :func:`points_offered`: benchmarks compare with it); results and keys are the same either way.
"""

import numbers
import os
import re
from dataclasses import dataclass

import cloudpickle

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.identity.code_identity import MemoDict
from arlo_dag.identity.hashing import hash_value

__all__ = ["Budget", "ResumePoint", "node_budget", "point_key", "stored_values", "latest_point", "prepare",
           "resume_point", "offer_point", "explain_note", "continued_from", "points_offered", "enabled", "RESUME_PARAM",
           "CHECKPOINT_PARAM", "DISABLE_ENV", "point_every", "finish", "POINT_EVERY_ENV"]

RESUME_PARAM = "block_resume_from"
CHECKPOINT_PARAM = "block_checkpoint"
DISABLE_ENV = "ARLO_DAG_NO_CONTINUATION"
POINT_EVERY_ENV = "ARLO_DAG_POINT_EVERY"
_STATE_FILE = "state.pkl"
_TALLY = MemoDict(offered=0, by_label={})  # process state (what benchmarks count), never part of a key
_NOTE = re.compile(r"continued from (?P<name>\w+)=(?P<value>\d+)")


@dataclass(frozen=True)
class Budget:
    """A node's budget: the param's name, this node's value and the checkpoint family's key."""

    name: str
    value: int
    family: str


@dataclass(frozen=True)
class ResumePoint:
    """What a stage resumes from: the budget ``value`` reached and the ``state`` it offered there."""

    value: int
    state: object


def enabled():
    """False when ``$ARLO_DAG_NO_CONTINUATION`` is set to a true value (1, true, yes)."""
    return os.environ.get(DISABLE_ENV, "").strip().lower() not in ("1", "true", "yes")


def point_every():
    """The spacing of the stored points: ``$ARLO_DAG_POINT_EVERY`` (an int >= 1; default 1, every point).

    Raises:
        ArloValueError: the variable is set to something else than an int >= 1.
    """
    raw = os.environ.get(POINT_EVERY_ENV, "").strip()
    if not raw:
        return 1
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


def point_key(family, value):
    """The store key of the point at ``value`` of ``family``."""
    return hash_value({"budget_point": family, "value": int(value)})


def _index_dir(store, family):
    return store.aux_path("points", family[:2], family)


def stored_values(store, family):
    """The budget values indexed for ``family`` (sorted; an entry may still have left the store)."""
    path = _index_dir(store, family)
    try:
        if getattr(store, "_local", False):
            names = os.listdir(path)
        else:
            store.fs.invalidate_cache(path)
            names = [p.rstrip("/").rsplit("/", 1)[-1] for p in store.fs.ls(path, detail=False)]
    except (FileNotFoundError, NotADirectoryError, OSError):
        return []
    return sorted(int(n) for n in names if n.isdigit())


def latest_point(store, budget, limit=None):
    """The :class:`ResumePoint` of the largest stored point ``<= limit`` (default: the budget's value)
    of ``budget``'s family, or None.  Points whose entry is gone or unreadable are passed over."""
    limit = budget.value if limit is None else limit
    for value in reversed([v for v in stored_values(store, budget.family) if v <= limit]):
        got = store.get(point_key(budget.family, value))
        if got is None:
            continue
        files, _manifest = got
        try:
            return ResumePoint(value=value, state=cloudpickle.loads(files[_STATE_FILE]))
        except Exception:  # noqa: BLE001 - an entry whose state no longer unpickles (a class gone): try lower
            continue
    return None


class _IndexMarker:
    """Handed to the writer as the write's "lease": released after the commit, it indexes the point
    (only when the entry is there, so an index never names a failed write)."""

    def __init__(self, store, family, value, key):
        self.store, self.family, self.value, self.key = store, family, value, key

    def release(self):
        if not self.store.contains(self.key):
            return
        path = f"{_index_dir(self.store, self.family)}/{self.value}"
        try:
            if getattr(self.store, "_local", False):
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "ab"):
                    pass
            else:
                self.store.fs.pipe_file(path, b"")
        except OSError:  # best effort: an unindexed point is only not reused
            pass


class _PointSink:
    """``params['block_checkpoint']``: stores the points the stage offers (``keep=False``: only counts
    them), every ``every``-th one and the run's last (see the module docstring)."""

    def __init__(self, node, store, writes, keep=True, every=1):
        self.node, self.store, self.writes, self.keep, self.every = node, store, writes, keep, every
        self._indexed = None  # the family's indexed values, listed at the first offer
        self._pending = None  # (value, key, files) of the last point offered and not written (every > 1)

    def _stored(self, value, key):
        if self._indexed is None:
            self._indexed = set(stored_values(self.store, self.node.budget.family))
        return value in self._indexed and self.store.contains(key)  # indexed, and still there

    def __call__(self, value, state):
        budget = self.node.budget
        value = int(value)
        key = point_key(budget.family, value)
        _TALLY["offered"] += 1
        _TALLY["by_label"][self.node.label] = _TALLY["by_label"].get(self.node.label, 0) + 1
        self._pending = None
        if not self.keep or self._stored(value, key):
            return
        files = {_STATE_FILE: cloudpickle.dumps(state)}  # now: the live state goes on changing
        if value % self.every and value < budget.value:
            self._pending = (value, key, files)  # written only if the stage stops here (finish)
            return
        self._write(value, key, files)

    def finish(self):
        """Write the last offered point when it was held back (the stage stopped before its budget)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            self._write(*pending)

    def _write(self, value, key, files):
        budget = self.node.budget
        meta = {"stage": f"{self.node.label} @{budget.name}={value}", "pipeline": getattr(self.node, "pipeline", ""),
                "continuation": {"family": budget.family, "budget": budget.name, "value": value}}
        marker = _IndexMarker(self.store, budget.family, value, key)
        if self.writes is not None:
            self.writes.put(self.store, key, files, meta, marker, durable=False)
        else:
            self.store.put(key, files, meta=meta, durable=False)
            marker.release()


def prepare(node, store, params, writes=None):
    """Give a node about to run its continuation params; return the record's note ('' when none).

    Adds ``params['block_checkpoint']`` (stores the points the stage offers) and, when the store holds
    a point of the node's family at or below its budget and the node is not forced,
    ``params['block_resume_from']`` (a :class:`ResumePoint`).  Nothing happens for a node without a
    budget, without a store, or with continuation turned off.

    Args:
        node (StageNode), store (Store, None), params (dict: the copy the stage gets, changed in place),
        writes (PendingWrites, None): where the points are written (None: at once).

    Returns:
        str: ``'continued from <name>=<value>'`` or ''.
    """
    budget = getattr(node, "budget", None)
    if budget is None or store is None or node.key is None:
        return ""
    params[CHECKPOINT_PARAM] = _PointSink(node, store, writes, keep=enabled(), every=point_every())
    if node.force or not enabled():
        return ""
    found = latest_point(store, budget)
    if found is None:
        return ""
    params[RESUME_PARAM] = found
    return f"continued from {budget.name}={found.value}"


def finish(params):
    """After the stage of a node :func:`prepare` gave params to returned or raised: write the last point
    it offered when the spacing held it back (a pruned or failed run keeps the state it reached)."""
    sink = params.get(CHECKPOINT_PARAM)
    if sink is not None:
        sink.finish()


def resume_point(params):
    """The :class:`ResumePoint` a stage resumes from, or None (start from scratch)."""
    return params.get(RESUME_PARAM)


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
    values = [v for v in stored_values(store, budget.family) if v <= budget.value]
    for value in reversed(values):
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
        return _TALLY["offered"]
    return sum(n for label, n in _TALLY["by_label"].items() if label_part in label)


def continued_from(record):
    """The budget value a :class:`StageRecord` continued from (None: it did not continue)."""
    match = _NOTE.search(getattr(record, "reason", "") or "")
    return None if match is None else int(match["value"])
