"""How budget points are written: serialised when offered, written in the background, and only when
worth it.

:class:`PointSink` is a stage's ``context.checkpoint`` (see
:mod:`arlo_dag.engine.continuation` for the contract).  A point is serialised at once (with the reducers
registered by :func:`register_point_reducer`) into the formats of :mod:`arlo_dag.engine.safe_formats`
(:func:`encode_state`: FQI's point, its regression targets and the generators' states, is JSON and
arrays, no pickle), handed to the run's writer, and indexed once its put has committed.  Each completed write is timed, per store, so the sink can skip a point whose write would
cost more than refitting it.
"""

import io
import os
import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol, cast

import cloudpickle

from arlo_dag.core.session import current_session
from arlo_dag.engine import safe_formats
from arlo_dag.engine.point_index import (
    STATE_BASE,
    TALLY,
    Itemised,
    ItemRefs,
    Onward,
    item_key,
    marker_path,
    point_key,
    stored_values,
)

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.point_index import Budget, ResumePoint
    from arlo_dag.engine.writer import PendingWrites
    from arlo_dag.identity.observed import Recording

__all__ = ["PointSink", "register_point_reducer", "dumps", "encode_state", "decode_state", "write_seconds"]

_WRITE_COST = current_session().memo("engine.point_sink.write_cost", kind="state")  # store root -> {"small": s per small point write, "bps": bytes/s of large ones}
_COST_LOCK = threading.Lock()
_SMALL = 256 * 1024  # writes below this many bytes measure the per-write overhead, the others the bandwidth
_REDUCERS = current_session().memo("engine.point_sink.reducers", kind="state")  # type -> how its objects are written in a point (register_point_reducer); process state


def register_point_reducer(cls: type, reduce: Callable[[Any], Any]) -> None:
    """Write the objects of exactly ``cls`` in budget points as ``reduce(obj)`` says (a ``__reduce__``
    tuple ``(rebuild, args)``; ``rebuild`` importable), e.g. a replay memory without its empty slots.
    Only points use it: stage outputs and keys are not concerned.  ``rebuild(*args)`` must give back an
    object that behaves exactly as ``obj`` did (bitwise continuation)."""
    _REDUCERS[cls] = reduce


class _PointPickler(cloudpickle.CloudPickler):  # type: ignore[misc]  # cloudpickle is read as Any
    """cloudpickle, with the reducers registered for points."""

    def reducer_override(self, obj: Any) -> Any:
        reduce = _REDUCERS.get(type(obj))
        if reduce is not None:
            return reduce(obj)
        return super().reducer_override(obj)


def dumps(state: Any) -> bytes:
    """``state`` as one cloudpickle, with the reducers registered for points (what points were before
    :func:`encode_state`)."""
    buffer = io.BytesIO()
    _PointPickler(buffer, protocol=cloudpickle.DEFAULT_PROTOCOL).dump(state)
    return buffer.getvalue()


_CLASSES = (Onward, ItemRefs)  # the dataclasses a point's JSON may hold


def encode_state(state: Any) -> dict[str, bytes]:
    """The files of a point's (or an itemised item's) ``state``: :func:`arlo_dag.engine.safe_formats.encode`
    under ``'state'``, with the registered reducers."""
    files: dict[str, bytes] = safe_formats.encode(state, STATE_BASE, reducers=_REDUCERS, classes=_CLASSES)
    return files


def decode_state(files: dict[str, bytes]) -> Any:
    """The state :func:`encode_state` wrote (or an older point's ``state.pkl``).

    Raises:
        UnsafeContentError, and what unpickling raises (see :func:`arlo_dag.engine.safe_formats.decode`).
    """
    return safe_formats.decode(files, STATE_BASE, classes=_CLASSES)


def _note_point_write(store: Any, n_bytes: int, seconds: float) -> None:
    """Record a completed point write of ``n_bytes`` in ``seconds`` (its put and its index marker)."""
    with _COST_LOCK:
        cost = _WRITE_COST.setdefault(store.root, {})
        if n_bytes < _SMALL:
            old = cost.get("small")
            cost["small"] = seconds if old is None else 0.7 * old + 0.3 * seconds
        elif seconds > 0:
            old, bps = cost.get("bps"), n_bytes / seconds
            cost["bps"] = bps if old is None else 0.7 * old + 0.3 * bps


def write_seconds(store: Any, n_bytes: int) -> float | None:
    """The measured seconds of a point write of ``n_bytes`` to ``store``, or None before it is known."""
    with _COST_LOCK:
        cost = dict(_WRITE_COST.get(store.root) or {})
    small: float | None = cost.get("small")
    bps: float | None = cost.get("bps")
    if n_bytes < _SMALL:
        return small
    if bps is None:
        return None
    return (small or 0.0) + n_bytes / bps


class _PointWrite:
    """One point's write.  The writer (:class:`~arlo_dag.engine.writer.PendingWrites`) gets :attr:`store`, the
    store as it is but for a timed ``put``, and this object as the write's lease: released after the
    commit, it indexes the point (only when the put succeeded, so an index never names a failed write) and
    records the write's seconds, its put and index marker together, as the store's point write cost."""

    def __init__(self, store: Any, family: str, value: int, key: str, is_onward: bool, n_bytes: int) -> None:
        self.family, self.value, self.key, self.is_onward, self.n_bytes = family, value, key, is_onward, n_bytes
        self.real = store
        self.store = _TimedPut(store, self)
        self.ok = False
        self.start: float | None = None

    def release(self) -> None:
        if not self.ok:
            return
        path = marker_path(self.real, {"family": self.family, "value": self.value, "onward": self.is_onward})
        if path is None:
            return
        try:
            if self.real.is_local:
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "ab"):
                    pass
            else:
                self.real.fs.pipe_file(path, b"")
        except OSError:  # best effort: an unindexed point is only not reused
            return
        TALLY["written"] += 1
        if self.start is not None:
            _note_point_write(self.real, self.n_bytes, time.perf_counter() - self.start)


class _TimedPut:
    """A store whose ``put`` notes when it started and whether it succeeded (everything else is the store's)."""

    def __init__(self, store: Any, write: _PointWrite) -> None:
        self._real, self._write = store, write

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)

    def put(self, key: str, files: dict[str, bytes], meta: dict[str, Any] | None = None, durable: bool = True) -> None:
        self._write.start = time.perf_counter()
        self._real.put(key, files, meta=meta, durable=durable)
        self._write.ok = True


class _BudgetNode(Protocol):
    """What a sink reads of its node (a :class:`~arlo_dag.engine.dag.StageNode`)."""

    @property
    def label(self) -> str: ...

    @property
    def pipeline(self) -> str: ...

    @property
    def budget(self) -> "Budget | None": ...


class PointSink:
    """A stage's ``context.checkpoint``: stores the points the stage offers (``keep=False``: only counts
    them); ``every=None``: those worth their write, else every ``every``-th one and the run's last (see the
    module docstring)."""

    def __init__(self, node: _BudgetNode, store: Any, writes: "PendingWrites | None", keep: bool = True,
                 every: int | None = None) -> None:
        self.node, self.store, self.keep, self.every = node, store, keep, every
        # a synchronous run (a Dask task) gets a writer of its own, waited for by finish()
        self._own = writes is None or not getattr(writes, "background", True)
        if self._own:
            from arlo_dag.engine.writer import PendingWrites

            writes = PendingWrites(background=True)
        assert writes is not None
        self.writes: PendingWrites = writes
        self._indexed: set[int] | None = None  # the family's indexed values, listed at the first offer
        self._pending: tuple[Any, ...] | None = None  # (value, key, files, onward) of the last point offered and not written (every > 1)
        self._last = time.perf_counter()  # when the stage last offered (or started)
        self._unstored = 0.0  # the stage's seconds since its last stored point: what skipping this one costs
        self._dump_seconds: float | None = None  # this node's last serialisation
        self._n_bytes: int | None = None
        self._decision: tuple[int, str] | None = None  # (value, decision) made by wants() for the next offer
        self._items_written: dict[str, int] = {}  # {name: n}: the items of the itemised lists already written (or read)
        self.skipped = 0
        self.recording: "Recording | None" = None  # the stage's Recording of its run-time inputs (set by prepare)

    def started(self) -> None:
        """The stage starts now (its seconds count from here)."""
        self._last = time.perf_counter()

    def _budget(self) -> "Budget":
        budget = self.node.budget
        assert budget is not None, "a PointSink's node has a budget"
        return budget

    def _stored(self, value: int, key: str) -> bool:
        if self._indexed is None:
            self._indexed = set(stored_values(self.store, self._budget().family))
        return value in self._indexed and bool(self.store.contains(key))  # indexed, and still there

    def _worth_writing(self) -> bool:
        """Whether the next point's write (serialisation and put, as last measured) costs less than the
        refit it saves (the stage's seconds since its last stored point).  Unmeasured: yes."""
        if self._dump_seconds is None:
            return True
        put = write_seconds(self.store, self._n_bytes or 0)
        if put is None:
            return True
        return self._unstored >= self._dump_seconds + put

    def _decide(self, value: int, key: str) -> str:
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

    def wants(self, value: int) -> bool:
        """Whether a point offered at ``value`` now would be serialised (to be written, or held for
        :meth:`finish`)."""
        value = int(value)
        return self._decide(value, point_key(self._budget().family, value)) == "write"

    def __call__(self, value: int, state: Any) -> None:
        budget = self._budget()
        value = int(value)
        key = point_key(budget.family, value)
        decision = self._decide(value, key)
        self._decision = None
        TALLY["offered"] += 1
        TALLY["by_label"][self.node.label] = TALLY["by_label"].get(self.node.label, 0) + 1
        self._pending = None
        try:
            if decision == "stored":
                self._unstored = 0.0
            if decision != "write":
                if decision == "skip" and self.keep:
                    self.skipped += 1
                return
            is_onward = isinstance(state, Onward)
            t, imports = time.perf_counter(), safe_formats.import_seconds()
            inner, new_items = self._split_items(state.state if is_onward else state)
            files = encode_state(Onward(inner) if is_onward else inner)  # now: the live state changes on
            self._dump_seconds = time.perf_counter() - t - (safe_formats.import_seconds() - imports)
            self._n_bytes = sum(len(b) for b in files.values())
            if self.every is not None and value % self.every and value < budget.value:
                self._pending = (value, key, files, is_onward, new_items)  # written if the stage stops here (finish)
                return
            self._write(value, key, files, is_onward, new_items)
        finally:
            self._last = time.perf_counter()  # the sink's own time is not the stage's

    def finish(self) -> None:
        """Write the last offered point when it was held back (the stage stopped before its budget), and
        wait for this node's own writer (when it has one)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            self._write(*pending)
        if self._own:
            self.writes.wait(raise_errors=False)

    def _meta(self, value: int, is_onward: bool) -> dict[str, Any]:
        """The point entry's manifest facts (a dict other checks may add to)."""
        budget = self._budget()
        meta: dict[str, Any] = {"stage": f"{self.node.label} @{budget.name}={value}", "pipeline": self.node.pipeline,
                "continuation": {"family": budget.family, "budget": budget.name, "value": value,
                                 "onward": is_onward}}
        if self.recording is not None:  # what the run had read by now: a later run continues only if it holds
            observed = self.recording.inputs_so_far()
            meta["observed"] = observed if observed is not None else [{"kind": "changed while the stage ran"}]
        return meta

    def resumed(self, found: "ResumePoint") -> None:
        """The run resumes from ``found``: its itemised lists' items are in the store already."""
        self._items_written = dict(found.items or {})  # type: ignore[call-overload]

    def _split_items(self, state: Any) -> tuple[Any, list[tuple[str, int, dict[str, bytes]]]]:
        """``(state with ItemRefs for its itemised lists, [(name, index, files)] of the items not written
        yet)``, serialised now (the items of a list that only grows do not change)."""
        if not isinstance(state, dict) or not any(isinstance(v, Itemised) for v in state.values()):
            return state, []
        state = dict(state)
        new: list[tuple[str, int, dict[str, bytes]]] = []
        for name, value in list(state.items()):
            if isinstance(value, Itemised):
                done = min(self._items_written.get(name, 0), len(value.items))
                new.extend((name, i, encode_state(value.items[i])) for i in range(done, len(value.items)))
                state[name] = ItemRefs(name=name, n=len(value.items))
        return state, new

    def _write(self, value: int, key: str, files: dict[str, bytes], is_onward: bool,
               new_items: Sequence[tuple[str, int, dict[str, bytes]]] = ()) -> None:
        self._unstored = 0.0
        budget = self._budget()
        family = budget.family
        for name, index, item_files in new_items:  # committed before the point (one writer, in order)
            meta = {"stage": f"{self.node.label} @{name}[{index}]", "pipeline": self.node.pipeline,
                    "continuation": {"family": family, "budget": budget.name, "item": name,
                                     "index": index}}
            self.writes.put(self.store, item_key(family, name, index), item_files, meta, None,
                            durable=False)
            self._items_written[name] = max(self._items_written.get(name, 0), index + 1)
        write = _PointWrite(self.store, family, value, key, is_onward, self._n_bytes or 0)
        # the store itself, seen through _TimedPut (a look-alike that times the write)
        self.writes.put(cast("Store", write.store), key, files, self._meta(value, is_onward), write, durable=False)
