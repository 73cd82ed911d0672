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

import io
import numbers
import os
import re
import threading
import time
from dataclasses import dataclass

import cloudpickle

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.identity.code_identity import MemoDict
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
_STATE_FILE = "state.pkl"
_ONWARD = ".onward"  # the suffix of an onward point's index marker
# process state (what benchmarks count, the measured point writes), never part of a key
_TALLY = MemoDict(offered=0, by_label={}, written=0)
_WRITE_COST = MemoDict()  # store root -> {"small": s per small point write, "bps": bytes/s of large ones}
_COST_LOCK = threading.Lock()
_SMALL = 256 * 1024  # writes below this many bytes measure the per-write overhead, the others the bandwidth
_REDUCERS = {}  # type -> how its objects are written in a point (register_point_reducer); process state


def register_point_reducer(cls, reduce):
    """Write the objects of exactly ``cls`` in budget points as ``reduce(obj)`` says (a ``__reduce__``
    tuple ``(rebuild, args)``; ``rebuild`` importable), e.g. a replay memory without its empty slots.
    Only points use it: stage outputs and keys are not concerned.  ``rebuild(*args)`` must give back an
    object that behaves exactly as ``obj`` did (bitwise continuation)."""
    _REDUCERS[cls] = reduce


class _PointPickler(cloudpickle.CloudPickler):
    """cloudpickle, with the reducers registered for points."""

    def reducer_override(self, obj):
        reduce = _REDUCERS.get(type(obj))
        if reduce is not None:
            return reduce(obj)
        return super().reducer_override(obj)


def _dumps(state):
    buffer = io.BytesIO()
    _PointPickler(buffer, protocol=cloudpickle.DEFAULT_PROTOCOL).dump(state)
    return buffer.getvalue()
_NOTE = re.compile(r"continued from (?P<name>\w+)=(?P<value>\d+)")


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
    observed: tuple = ()  # the run-time inputs the run that stored it had read (they still hold)


@dataclass(frozen=True)
class Onward:
    """A point's state that continues a run past its value but does not hold the result at it (see
    :func:`onward`)."""

    state: object


@dataclass(frozen=True)
class Itemised:
    """A list in a point's state that only grows from one point to the next (see :func:`itemised`)."""

    items: list


@dataclass(frozen=True)
class _ItemRefs:
    """What a point's state holds in place of an :class:`Itemised` list: its name and length."""

    name: str
    n: int


def itemised(items):
    """Mark a list of an offered dict state (a value of its top level) as one that only grows by appending:
    each item is written once, as its own entry, and a point holds only how many there are.

    ``offer_point(params, k, {"run": run, "points": itemised(points)})``: without it the point at ``k``
    would hold every item again (the online loop's evaluation points: ``k`` policies at epoch ``k``, so the
    points of a run would grow as ``k**2``).  :func:`resume_point` gives the list back (a point whose items
    are not all in the store is passed over).  Items must not change once offered.
    """
    return Itemised(list(items))


def item_key(family, name, index):
    """The store key of item ``index`` of the :func:`itemised` list ``name`` of ``family``'s points."""
    return hash_value({"budget_item": family, "name": name, "index": int(index)})


def onward(state):
    """Mark an offered ``state`` as enough to continue past its value but not to return the result at it.

    ``offer_point(params, k, onward(state))``: the point at ``k`` is then only given to runs whose budget is
    larger than ``k`` (:func:`resume_point` returns ``state`` itself).  FQI offers its next regression
    targets this way instead of the forest it fitted at ``k``.
    """
    return Onward(state)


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


def point_key(family, value):
    """The store key of the point at ``value`` of ``family``."""
    return hash_value({"budget_point": family, "value": int(value)})


def _index_dir(store, family):
    return store.aux_path("points", family[:2], family)


def _marker_name(value, is_onward):
    return f"{int(value)}{_ONWARD if is_onward else ''}"


def _indexed(store, family):
    """``{value: onward}`` of the points indexed for ``family`` (a value indexed both ways counts as whole)."""
    path = _index_dir(store, family)
    try:
        if getattr(store, "_local", False):
            names = os.listdir(path)
        else:
            store.fs.invalidate_cache(path)
            names = [p.rstrip("/").rsplit("/", 1)[-1] for p in store.fs.ls(path, detail=False)]
    except (FileNotFoundError, NotADirectoryError, OSError):
        return {}
    out = {}
    for name in names:
        base = name[: -len(_ONWARD)] if name.endswith(_ONWARD) else name
        if base.isdigit():
            out[int(base)] = out.get(int(base), True) and name.endswith(_ONWARD)
    return out


def marker_path(store, meta):
    """The index marker of the point whose entry's manifest ``meta['continuation']`` is ``meta`` (what an
    eviction removes with the entry), or None for an entry that has no marker (an :func:`itemised` item)."""
    if not isinstance(meta, dict) or not isinstance(meta.get("family"), str) or meta.get("value") is None:
        return None
    family = meta["family"]
    return f"{_index_dir(store, family)}/{_marker_name(meta['value'], bool(meta.get('onward')))}"


def stored_values(store, family):
    """The budget values indexed for ``family`` (sorted; an entry may still have left the store)."""
    return sorted(_indexed(store, family))


def _candidates(store, budget, limit=None):
    """The indexed values a run of ``budget`` could resume from, largest first: ``<= limit`` (default: the
    budget's value), an onward point only below it."""
    limit = budget.value if limit is None else limit
    indexed = _indexed(store, budget.family)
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
            state = cloudpickle.loads(files[_STATE_FILE])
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
    if not isinstance(state, dict) or not any(isinstance(v, _ItemRefs) for v in state.values()):
        return state, {}
    state, counts = dict(state), {}
    for name, refs in list(state.items()):
        if not isinstance(refs, _ItemRefs):
            continue
        items = []
        for index in range(refs.n):
            got = store.get(item_key(family, refs.name, index))
            if got is None:
                return None, None
            try:
                items.append(cloudpickle.loads(got[0][_STATE_FILE]))
            except Exception:  # noqa: BLE001 - an item that no longer unpickles
                return None, None
        state[name], counts[refs.name] = items, refs.n
    return state, counts


def _note_point_write(store, n_bytes, seconds):
    """Record a completed point write of ``n_bytes`` in ``seconds`` (its put and its index marker)."""
    with _COST_LOCK:
        cost = _WRITE_COST.setdefault(store.root, {})
        if n_bytes < _SMALL:
            old = cost.get("small")
            cost["small"] = seconds if old is None else 0.7 * old + 0.3 * seconds
        elif seconds > 0:
            old, bps = cost.get("bps"), n_bytes / seconds
            cost["bps"] = bps if old is None else 0.7 * old + 0.3 * bps


def _write_seconds(store, n_bytes):
    """The measured seconds of a point write of ``n_bytes`` to ``store``, or None before it is known."""
    with _COST_LOCK:
        cost = dict(_WRITE_COST.get(store.root) or {})
    if n_bytes < _SMALL:
        return cost.get("small")
    if cost.get("bps") is None:
        return None
    return (cost.get("small") or 0.0) + n_bytes / cost["bps"]


class _PointWrite:
    """One point's write.  The writer (:class:`~arlo_dag.engine.writer.PendingWrites`) gets :attr:`store`, the
    store as it is but for a timed ``put``, and this object as the write's lease: released after the
    commit, it indexes the point (only when the put succeeded, so an index never names a failed write) and
    records the write's seconds, its put and index marker together, as the store's point write cost."""

    def __init__(self, store, family, value, key, is_onward, n_bytes):
        self.family, self.value, self.key, self.is_onward, self.n_bytes = family, value, key, is_onward, n_bytes
        self.real = store
        self.store = _TimedPut(store, self)
        self.ok, self.start = False, None

    def release(self):
        if not self.ok:
            return
        path = marker_path(self.real, {"family": self.family, "value": self.value, "onward": self.is_onward})
        try:
            if getattr(self.real, "_local", False):
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "ab"):
                    pass
            else:
                self.real.fs.pipe_file(path, b"")
        except OSError:  # best effort: an unindexed point is only not reused
            return
        _TALLY["written"] += 1
        if self.start is not None:
            _note_point_write(self.real, self.n_bytes, time.perf_counter() - self.start)


class _TimedPut:
    """A store whose ``put`` notes when it started and whether it succeeded (everything else is the store's)."""

    def __init__(self, store, write):
        self._real, self._write = store, write

    def __getattr__(self, name):
        return getattr(self._real, name)

    def put(self, key, files, meta=None, durable=True):
        self._write.start = time.perf_counter()
        self._real.put(key, files, meta=meta, durable=durable)
        self._write.ok = True


class _PointSink:
    """``params['block_checkpoint']``: stores the points the stage offers (``keep=False``: only counts
    them); ``every=None``: those worth their write, else every ``every``-th one and the run's last (see the
    module docstring)."""

    def __init__(self, node, store, writes, keep=True, every=None):
        self.node, self.store, self.keep, self.every = node, store, keep, every
        # a synchronous run (a Dask task) gets a writer of its own, waited for by finish()
        self._own = writes is None or not getattr(writes, "background", True)
        if self._own:
            from arlo_dag.engine.writer import PendingWrites

            writes = PendingWrites(background=True)
        self.writes = writes
        self._indexed = None  # the family's indexed values, listed at the first offer
        self._pending = None  # (value, key, files, onward) of the last point offered and not written (every > 1)
        self._last = time.perf_counter()  # when the stage last offered (or started)
        self._unstored = 0.0  # the stage's seconds since its last stored point: what skipping this one costs
        self._dump_seconds, self._n_bytes = None, None  # this node's last serialisation
        self._decision = None  # (value, decision) made by wants() for the next offer
        self._items_written = {}  # {name: n}: the items of the itemised lists already written (or read)
        self.skipped = 0
        self.recording = None  # the stage's Recording of its run-time inputs (set by prepare)

    def started(self):
        """The stage starts now (its seconds count from here)."""
        self._last = time.perf_counter()

    def _stored(self, value, key):
        if self._indexed is None:
            self._indexed = set(stored_values(self.store, self.node.budget.family))
        return value in self._indexed and self.store.contains(key)  # indexed, and still there

    def _worth_writing(self):
        """Whether the next point's write (serialisation and put, as last measured) costs less than the
        refit it saves (the stage's seconds since its last stored point).  Unmeasured: yes."""
        if self._dump_seconds is None:
            return True
        put = _write_seconds(self.store, self._n_bytes)
        if put is None:
            return True
        return self._unstored >= self._dump_seconds + put

    def _decide(self, value, key):
        """``'stored'`` (already in the store), ``'skip'`` (not kept, or not worth its write) or ``'write'``,
        made once per value (:meth:`wants` may ask before the stage builds the state)."""
        if self._decision is not None and self._decision[0] == value:
            return self._decision[1]
        self._unstored += time.perf_counter() - self._last
        self._last = time.perf_counter()
        if not self.keep:
            decision = "skip"
        elif self._stored(value, key):
            decision = "stored"
        elif self.every is None and not self._worth_writing():
            decision = "skip"
        else:
            decision = "write"
        self._decision = (value, decision)
        self._last = time.perf_counter()  # the sink's own time is not the stage's
        return decision

    def wants(self, value):
        """Whether a point offered at ``value`` now would be serialised (to be written, or held for
        :meth:`finish`)."""
        value = int(value)
        return self._decide(value, point_key(self.node.budget.family, value)) == "write"

    def __call__(self, value, state):
        budget = self.node.budget
        value = int(value)
        key = point_key(budget.family, value)
        decision = self._decide(value, key)
        self._decision = None
        _TALLY["offered"] += 1
        _TALLY["by_label"][self.node.label] = _TALLY["by_label"].get(self.node.label, 0) + 1
        self._pending = None
        try:
            if decision == "stored":
                self._unstored = 0.0
            if decision != "write":
                if decision == "skip" and self.keep:
                    self.skipped += 1
                return
            is_onward = isinstance(state, Onward)
            t = time.perf_counter()
            inner, new_items = self._split_items(state.state if is_onward else state)
            files = {_STATE_FILE: _dumps(Onward(inner) if is_onward else inner)}  # now: the live state changes on
            self._dump_seconds, self._n_bytes = time.perf_counter() - t, len(files[_STATE_FILE])
            if self.every is not None and value % self.every and value < budget.value:
                self._pending = (value, key, files, is_onward, new_items)  # written if the stage stops here (finish)
                return
            self._write(value, key, files, is_onward, new_items)
        finally:
            self._last = time.perf_counter()  # the sink's own time is not the stage's

    def finish(self):
        """Write the last offered point when it was held back (the stage stopped before its budget), and
        wait for this node's own writer (when it has one)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            self._write(*pending)
        if self._own:
            self.writes.wait(raise_errors=False)

    def _meta(self, value, is_onward):
        """The point entry's manifest facts (a dict other checks may add to)."""
        budget = self.node.budget
        meta = {"stage": f"{self.node.label} @{budget.name}={value}", "pipeline": getattr(self.node, "pipeline", ""),
                "continuation": {"family": budget.family, "budget": budget.name, "value": value,
                                 "onward": is_onward}}
        if self.recording is not None:  # what the run had read by now: a later run continues only if it holds
            observed = self.recording.inputs_so_far()
            meta["observed"] = observed if observed is not None else [{"kind": "changed while the stage ran"}]
        return meta

    def resumed(self, found):
        """The run resumes from ``found``: its itemised lists' items are in the store already."""
        self._items_written = dict(found.items or {})

    def _split_items(self, state):
        """``(state with _ItemRefs for its itemised lists, [(name, index, bytes)] of the items not written
        yet)``, serialised now (the items of a list that only grows do not change)."""
        if not isinstance(state, dict) or not any(isinstance(v, Itemised) for v in state.values()):
            return state, []
        state, new = dict(state), []
        for name, value in list(state.items()):
            if isinstance(value, Itemised):
                done = min(self._items_written.get(name, 0), len(value.items))
                new.extend((name, i, _dumps(value.items[i])) for i in range(done, len(value.items)))
                state[name] = _ItemRefs(name=name, n=len(value.items))
        return state, new

    def _write(self, value, key, files, is_onward, new_items=()):
        self._unstored = 0.0
        family = self.node.budget.family
        for name, index, blob in new_items:  # committed before the point (one writer, in order)
            meta = {"stage": f"{self.node.label} @{name}[{index}]", "pipeline": getattr(self.node, "pipeline", ""),
                    "continuation": {"family": family, "budget": self.node.budget.name, "item": name,
                                     "index": index}}
            self.writes.put(self.store, item_key(family, name, index), {_STATE_FILE: blob}, meta, None,
                            durable=False)
            self._items_written[name] = max(self._items_written.get(name, 0), index + 1)
        write = _PointWrite(self.store, family, value, key, is_onward, self._n_bytes or 0)
        self.writes.put(write.store, key, files, self._meta(value, is_onward), write, durable=False)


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
    sink = params[CHECKPOINT_PARAM] = _PointSink(node, store, writes, keep=enabled(), every=point_every())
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
        return _TALLY["offered"]
    return sum(n for label, n in _TALLY["by_label"].items() if label_part in label)


def points_written():
    """How many budget points this process has written to a store (committed and indexed)."""
    return _TALLY["written"]


def continued_from(record):
    """The budget value a :class:`StageRecord` continued from (None: it did not continue)."""
    match = _NOTE.search(getattr(record, "reason", "") or "")
    return None if match is None else int(match["value"])
