"""One node of a plan, run or loaded: :func:`execute_node` and the :class:`StageRecord` it returns.

A hit loads the node's entry from the store; a miss takes the key's lease (so concurrent runs compute it
once, see :mod:`arlo_dag.engine.lease`), runs the stage, and hands the serialised output to the run's
background writes (:mod:`arlo_dag.engine.writer`) after the store policy decided whether it is worth
storing (:mod:`arlo_dag.engine.store_policy`).  A stage that declares a ``context`` parameter gets its
:class:`~arlo_dag.engine.stage_context.StageContext` (the run's services and its budget continuation).
"""

import time
from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import ArloValueError, DataSetError, StageError
from arlo_dag.core.seeding import seeded_global_generators
from arlo_dag.engine import continuation, observed_index, store_trust
from arlo_dag.engine.lease import acquire as acquire_lease
from arlo_dag.engine.lease import wait_released
from arlo_dag.engine.output import BlockOutput
from arlo_dag.engine.outputs_io import load_output, serialise_output
from arlo_dag.engine.safe_formats import import_seconds
from arlo_dag.engine.stage_context import StageContext, accepts_context
from arlo_dag.engine.stage_record import StageRecord
from arlo_dag.engine.store_policy import DEFAULT_POLICY
from arlo_dag.engine.writer import PendingWrites
from arlo_dag.identity.observed import Recording, UnstableInput

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.dag import Source, StageNode

__all__ = ["StageRecord", "execute_node", "NodeResult"]

NodeResult = tuple[BlockOutput, Any, StageRecord]
"""``(BlockOutput, data_holder_key, StageRecord)``: what :func:`execute_node` returns for a node."""


def execute_node(node: "StageNode", upstream: NodeResult | None, source: "Source", store: "Store | None",
                 inputs: Mapping[str, NodeResult] | None = None, writes: PendingWrites | None = None,
                 context: StageContext | None = None) -> NodeResult:
    """Run (or load) one node.

    The node's key is its plan key, unless an upstream's output was found under another key (its stage
    read files or variables: :mod:`arlo_dag.engine.observed_index`); then it is derived from the plan key
    and those keys.  A lookup takes the entry stored under that key, or else the newest variant whose
    recorded inputs (files, environment variables, modules) all still hold.

    On a miss the node takes the store's lease of its key (:mod:`arlo_dag.engine.lease`): when another
    run is computing the same key, it waits for that entry and loads it instead of computing.  The
    stage runs with Python's, NumPy's and (when imported) torch's global generators seeded from the
    node's seed (and restored afterwards), and with its reads recorded
    (:class:`~arlo_dag.identity.observed.Recording`).  Whether the output is stored whole, compressed or
    skipped is decided by :class:`~arlo_dag.engine.store_policy.StorePolicy` and recorded in
    ``StageRecord.stored``.

    Args:
        node (StageNode): the node.
        upstream (tuple, None): ``(BlockOutput, data_holder_key, StageRecord)`` of the upstream node.
        source (Source): the plan's inputs (used when the node has no upstream).
        store (Store, None): the cache; None runs without one.
        inputs (dict, None): ``{local_name: (BlockOutput, data_holder_key, StageRecord)}`` of the node's
            further inputs (``node.inputs``); the stage gets ``params['inputs'] = {local_name: BlockOutput}``.
        writes (PendingWrites, None): where the output's entry is written (in the background, see
            :mod:`arlo_dag.engine.writer`); None writes it before returning.
        context (StageContext, None): the run's services (store, executor, progress, logger); the node's
            budget continuation is added to it.  None: a context holding only ``store``.

    Returns:
        tuple: ``(BlockOutput, data_holder_key, StageRecord)``.

    Raises:
        StageError: when the stage returns something that is not a BlockOutput; any exception of
            the stage itself propagates unchanged, and nothing is stored.
    """
    return _NodeRun(node, upstream, source, store, inputs, writes, context).run()


class _NodeRun:
    """The state of one :func:`execute_node` call: its key, whether it is cacheable, its lease."""

    def __init__(self, node: "StageNode", upstream: NodeResult | None, source: "Source", store: "Store | None",
                 inputs: Mapping[str, NodeResult] | None, writes: PendingWrites | None,
                 context: StageContext | None) -> None:
        self.start = time.perf_counter()
        self.source, self.store, self.writes = source, store, writes
        self.inputs: Mapping[str, NodeResult] = inputs or {}
        self.upstream_output: BlockOutput | None = upstream[0] if upstream is not None else None
        self.upstream_holder: Any = upstream[1] if upstream is not None else None
        self.context = context if context is not None else StageContext(store=store)
        self.static_key = node.key
        self.cacheable = store is not None and node.key is not None
        self.unkeyed_upstream = ""
        self.lineages: list[str] = []
        self.changes: list[str] = []  # for each stored variant passed over, what changed
        self.lease: Any = None
        self.node = self._rebased(node, upstream)

    def _rebased(self, node: "StageNode", upstream: NodeResult | None) -> "StageNode":
        """The node keyed on its upstreams' entries (:func:`observed_index.rebased`); an upstream that ran
        uncached makes it uncached."""
        if not self.cacheable:
            return node
        records = [u[2] for u in [upstream, *(self.inputs.get(n) for n in node.inputs)]
                   if u is not None and len(u) > 2]
        if any(r.key is None for r in records):  # an upstream ran uncached (a file changed as it read it)
            self.cacheable, self.unkeyed_upstream = False, "an upstream stage is not cached"
            return node
        self.lineages = [r.lineage for r in records]
        rebased: StageNode = observed_index.rebased(node, self.lineages)
        return rebased

    @property
    def _keyed(self) -> tuple["Store", str]:
        """The store and the key of a cacheable node (asked only on the cached path)."""
        store, key = self.store, self.node.key
        assert store is not None and key is not None, "the store of an uncached node"
        return store, key

    def run(self) -> NodeResult:
        if self.cacheable and not self.node.force:
            hit = self._lookup()
            if hit is not None:
                return hit
        try:
            return self._compute()
        finally:
            if self.lease is not None:
                self.lease.release()

    def _lookup(self) -> NodeResult | None:
        """The stored entry, or None after taking the key's lease (waiting for another run computing it)."""
        hit = self._hit(changes=self.changes)
        if hit is not None:
            return hit
        store, key = self._keyed
        if store_trust.was_refused(store, key):  # said in the record, which comes back from a Dask worker
            self.changes.insert(0, store_trust.REFUSED_NOTE)
        self.lease = acquire_lease(store, key)
        if self.lease is None:  # another run is computing this very entry: wait for it
            waited = wait_released(store, key)
            hit = self._hit(reason=f"computed meanwhile by another run (waited {waited:.2f} s)")
            if hit is not None:
                return hit
            self.lease = acquire_lease(store, key)  # None again: a third run started it; compute anyway
        return None

    def _hit(self, reason: str = "", changes: list[str] | None = None) -> NodeResult | None:
        """``(output, holder, record)`` of the node's stored entry, or None when there is none.

        The entry under the node's key comes first; then the newest variant whose recorded inputs hold
        (``changes`` receives, for each variant passed over, what changed).
        """
        node = self.node
        store, static = self._keyed
        known = (self.upstream_holder, self.upstream_output.train_data) \
            if self.upstream_holder is not None and self.upstream_output is not None else None
        key: str | None = static
        observed: list[dict[str, Any]] = []
        loaded = load_output(store, static, known_data=known)
        if loaded is None:
            key, found, passed = observed_index.matching_variant(store, static)
            observed = found or []
            if changes is not None:
                changes.extend(f"an input changed since it was stored: {c}" for c in passed)
            loaded = load_output(store, key, known_data=known) if key is not None else None
        if loaded is None:
            return None
        output, holder = loaded
        output = _merge(node, self.upstream_output, output)
        return output, holder, StageRecord(node.name, node.label, key, "hit", time.perf_counter() - self.start,
                                           reason=reason, static_key=self.static_key, observed=observed or [],
                                           lineage=observed_index.lineage(observed, self.lineages))

    def _params(self) -> dict[str, Any]:
        """The params the stage gets: the node's, with the upstream outputs it reads."""
        params = dict(self.node.params)
        if self.node.inject_upstream:
            params["upstream"] = self.upstream_output
        if self.node.inputs:
            params["inputs"] = {name: self.inputs[name][0] for name in self.node.inputs}
        return params

    def _compute(self) -> NodeResult:
        """Run the stage (resuming from its family's largest stored point, when it has a budget) and store
        its output."""
        node, store = self.node, self.store if self.cacheable else None
        if self.upstream_output is None:
            data, env = self.source.train_data, self.source.env
        else:
            data, env = self.upstream_output.train_data, self.upstream_output.env
        params = self._params()
        recording = _recording(node, store) if store is not None else None
        prepared = continuation.prepare(node, store, self.writes, recording=recording)
        context = replace(self.context, resume_from=prepared.resume_from, checkpoint=prepared.checkpoint)
        try:
            output = _call_stage(node, params, data, env, recording, context)
        finally:
            continuation.finish(context)  # a stage stopped early (pruned) keeps the last point it reached
        if not isinstance(output, BlockOutput):
            raise StageError(f"Stage {node.label} returned {type(output).__name__}, expected a BlockOutput.")
        observed: list[dict[str, Any]] = []
        unstable = ""
        if recording is not None:
            try:
                observed = recording.inputs()
            except UnstableInput as exc:
                unstable = f"not stored: {exc}"
        holder, stored, entry_key = None, "", node.key
        if store is not None and not unstable:
            holder, stored, entry_key = self._store(output, observed, time.perf_counter() - self.start)
        return self._record(output, holder, entry_key, stored, observed, unstable, prepared.note)

    def _store(self, output: BlockOutput, observed: list[dict[str, Any]],
               seconds: float) -> tuple[Any, str, str | None]:
        """Store ``output`` under its entry key (the variant key of the inputs it read, if any)."""
        node = self.node
        store, key = self._keyed
        entry_key = observed_index.variant_key(key, observed) if observed else key
        holder, stored = _store(node, store, output, self.upstream_output, self.upstream_holder, seconds,
                                self.writes, self.lease, entry_key, observed)
        self.lease = None  # the write releases it
        if observed and not stored.startswith("skipped"):
            observed_index.add_variant(store, key, entry_key, observed)
        return holder, stored, entry_key

    def _record(self, output: BlockOutput, holder: Any, entry_key: str | None, stored: str,
                observed: list[dict[str, Any]], unstable: str, continued: str) -> NodeResult:
        node = self.node
        output = _merge(node, self.upstream_output, output)
        kept = self.cacheable and not unstable
        status = ("forced" if node.force else "miss") if kept else "uncached"
        if not self.cacheable:
            reason = self.unkeyed_upstream or node.unhashable_reason or "no store"
        else:
            reason = "; ".join(r for r in (unstable, continued, *self.changes[:1]) if r)
        return output, holder, StageRecord(node.name, node.label, entry_key if kept else None, status,
                                           time.perf_counter() - self.start, reason=reason, stored=stored,
                                           static_key=self.static_key, observed=observed,
                                           lineage=observed_index.lineage(observed, self.lineages))


def _recording(node: "StageNode", store: Any) -> Recording:
    """The :class:`Recording` of a node's run: the store's folder and what the static key covers left out."""
    observe = node.observe or {}
    local = store.base if store is not None and store.is_local else None
    return Recording(exclude=(local,) if local else (), static_modules=observe.get("modules", ()),
                     static_libraries=observe.get("libraries", ()),
                     all_user_modules=bool(observe.get("all_user_modules")))


def _store(node: "StageNode", store: Any, output: BlockOutput, upstream_output: BlockOutput | None,
           upstream_holder: Any, seconds: float, writes: PendingWrites | None, lease: Any, key: str,
           observed: list[dict[str, Any]]) -> tuple[Any, str]:
    """Serialise ``output``, decide how (or whether) to store it, and hand it to ``writes`` under ``key``
    (with the run-time inputs it depends on, ``observed``, in its manifest).

    Returns:
        tuple: ``(holder, decision)``: the key of the entry holding the output's dataset (None when the
        output is not stored and holds its own dataset) and the store policy's decision.
    """
    passthrough = upstream_output is not None and output.train_data is upstream_output.train_data
    if node.force:
        store.delete(key)  # replaced only now that the new output exists
    t, imports = time.perf_counter(), import_seconds()
    files, refs, holder = serialise_output(output, key, upstream_holder if passthrough else None)
    policy = getattr(store, "store_policy", None) or DEFAULT_POLICY  # a format library's first import left out:
    kept, decision = policy.decide(store, files, seconds, time.perf_counter() - t - (import_seconds() - imports))
    if kept is None:
        if lease is not None:
            lease.release()
        return (upstream_holder if passthrough else None), str(decision)
    meta = {"stage": node.label, "seconds": seconds, "pipeline": node.pipeline, "refs": refs, "stored": decision}
    if observed:
        meta.update(base=node.key, observed=observed)
    (writes if writes is not None else PendingWrites(background=False)).put(store, key, dict(kept), meta, lease)
    return holder, str(decision)


def _call_stage(node: "StageNode", params: dict[str, Any], data: Any, env: Any, recording: Recording | None,
                context: StageContext) -> Any:
    """Run the stage (its reads recorded by ``recording``, global generators seeded from its seed, given
    ``context`` when it declares that parameter); a dataset error or a read of a param the stage was not
    given names the block.

    Raises:
        DataSetError: the stage's, with the block named; ArloValueError: the stage read a param it was not
        given; what the stage raises.
    """
    block = node.block_name
    extra = {"context": context} if accepts_context(node.fn) else {}
    try:
        with seeded_global_generators(node.seed):
            if recording is None:
                return node.fn(params, data, env, node.seed, **extra)
            with recording:
                return node.fn(params, data, env, node.seed, **extra)
    except DataSetError as exc:
        raise type(exc)(f"Block '{block}' ({node.label}): {exc}") from exc
    except KeyError as exc:
        missing = exc.args[0] if exc.args else None
        if isinstance(missing, str) and missing not in params and exc.__traceback__ is not None \
                and exc.__traceback__.tb_next is not None and exc.__traceback__.tb_next.tb_next is None:
            raise ArloValueError(f"Block '{block}' ({node.label}): its stage reads params[{missing!r}], which is "
                                 f"not one of its hyper-parameters or settings (it has {sorted(params)}); add it to "
                                 "default_algo_params() or stage_settings().") from exc
        raise


def _merge(node: "StageNode", upstream_output: BlockOutput | None, output: BlockOutput) -> BlockOutput:
    if node.merge_into_upstream and upstream_output is not None:
        merged: BlockOutput = upstream_output.replace(policy_eval=output.policy_eval)
        return merged
    return output
