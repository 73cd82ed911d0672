"""One node of a plan, run or loaded: :func:`execute_node` and the :class:`StageRecord` it returns.

A hit loads the node's entry from the store; a miss takes the key's lease (so concurrent runs compute it
once, see :mod:`arlo_dag.engine.lease`), runs the stage, and hands the serialised output to the run's
background writes (:mod:`arlo_dag.engine.writer`) after the store policy decided whether it is worth
storing (:mod:`arlo_dag.engine.store_policy`).
"""

import time
from dataclasses import asdict, dataclass

from arlo_dag.core.errors import ArloValueError, DataSetError, StageError
from arlo_dag.core.seeding import seeded_global_generators
from arlo_dag.engine import continuation, observed_index, store_trust
from arlo_dag.engine.lease import acquire as acquire_lease
from arlo_dag.engine.lease import wait_released
from arlo_dag.engine.output import BlockOutput
from arlo_dag.engine.outputs_io import load_output, serialise_output
from arlo_dag.engine.safe_formats import import_seconds
from arlo_dag.engine.store_policy import DEFAULT_POLICY
from arlo_dag.engine.writer import PendingWrites
from arlo_dag.identity.observed import Recording, UnstableInput

__all__ = ["StageRecord", "execute_node"]


@dataclass
class StageRecord:
    """What happened to one node.

    Attributes:
        status (str): 'hit', 'miss', 'forced' (run although stored: ``--recompute``) or 'uncached'.
        reason (str): for 'uncached', why the stage could not be keyed; for a 'hit' that another run
            computed while this one waited for it, that fact and the wait.
        stored (str): for a stage that ran with a store, what became of its output: 'stored',
            'compressed (<ratio>x)' or 'skipped: <size>, <s> to compute vs <s> to store+load' (see
            :mod:`arlo_dag.engine.store_policy`); '' otherwise.
        key (str, None): the key of the entry that holds (or would hold) the output: the static key
            (``static_key``) when the stage read nothing outside it, else the variant key of the inputs
            it read (see :mod:`arlo_dag.engine.observed_index`); downstream stages are keyed on it.
        static_key (str, None): the node's key as the plan computed it.
        observed (list[dict]): the run-time inputs the output depends on (files, environment
            variables, modules: see :mod:`arlo_dag.identity.observed`).
        lineage (str): the digest of the run-time inputs the output depends on, its own and its
            upstreams' (:func:`arlo_dag.engine.observed_index.lineage`); ``""`` when there are none.
    """

    name: str
    label: str
    key: object
    status: str
    seconds: float
    reason: str = ""
    stored: str = ""
    static_key: object = None
    observed: list = None
    lineage: str = ""

    def as_dict(self):
        return asdict(self)


def _inputs(node, upstream_output, source):
    if upstream_output is None:
        return source.train_data, source.env
    return upstream_output.train_data, upstream_output.env


def execute_node(node, upstream, source, store, inputs=None, writes=None):  # noqa: C901
    """Run (or load) one node.

    Args:
        node (StageNode): the node.
        upstream (tuple, None): ``(BlockOutput, data_holder_key, StageRecord)`` of the upstream node.
        source (Source): the plan's inputs (used when the node has no upstream).
        store (Store, None): the cache; None runs without one.
        inputs (dict, None): ``{local_name: (BlockOutput, data_holder_key, StageRecord)}`` of the node's
            further inputs (``node.inputs``); the stage gets ``params['inputs'] = {local_name: BlockOutput}``.
        writes (PendingWrites, None): where the output's entry is written (in the background, see
            :mod:`arlo_dag.engine.writer`); None writes it before returning.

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

    Returns:
        tuple: ``(BlockOutput, data_holder_key, StageRecord)``.

    Raises:
        StageError: when the stage returns something that is not a BlockOutput; any exception of
            the stage itself propagates unchanged, and nothing is stored.
    """
    start = time.perf_counter()
    upstream_output, upstream_holder = (upstream[0], upstream[1]) if upstream is not None else (None, None)
    cacheable = store is not None and node.key is not None
    static_key = node.key
    unkeyed_upstream = ""
    upstream_lineages = []
    if cacheable:
        records = [u[2] for u in [upstream, *((inputs or {}).get(n) for n in node.inputs)]
                   if u is not None and len(u) > 2]
        if any(r.key is None for r in records):  # an upstream ran uncached (a file changed as it read it)
            cacheable, unkeyed_upstream = False, "an upstream stage is not cached"
        else:
            upstream_lineages = [r.lineage for r in records]
            node = observed_index.rebased(node, upstream_lineages)
    lease = None
    changes = []
    if cacheable and not node.force:
        hit = _hit(node, store, upstream_output, upstream_holder, start, static_key, upstream_lineages, changes=changes)
        if hit is not None:
            return hit
        if store_trust.was_refused(store, node.key):  # said in the record, which comes back from a Dask worker
            changes.insert(0, store_trust.REFUSED_NOTE)
        lease = acquire_lease(store, node.key)
        if lease is None:  # another run is computing this very entry: wait for it
            waited = wait_released(store, node.key)
            hit = _hit(node, store, upstream_output, upstream_holder, start, static_key, upstream_lineages,
                       reason=f"computed meanwhile by another run (waited {waited:.2f} s)")
            if hit is not None:
                return hit
            lease = acquire_lease(store, node.key)  # None again: a third run started it; compute anyway
    stored = ""
    observed, unstable = [], ""
    entry_key = node.key
    try:
        data, env = _inputs(node, upstream_output, source)
        params = dict(node.params)
        if node.inject_upstream:
            params["upstream"] = upstream_output
        if node.inputs:
            params["inputs"] = {name: (inputs or {})[name][0] for name in node.inputs}
        # a budget node resumes from its family's largest stored point and offers its own
        recording = _recording(node, store) if cacheable else None
        continued = continuation.prepare(node, store if cacheable else None, params, writes, recording=recording)
        try:
            output = _call_stage(node, params, data, env, recording)
        finally:
            continuation.finish(params)  # a stage stopped early (pruned) keeps the last point it reached
        if not isinstance(output, BlockOutput):
            raise StageError(f"Stage {node.label} returned {type(output).__name__}, expected a BlockOutput.")
        if recording is not None:
            try:
                observed = recording.inputs()
            except UnstableInput as exc:
                unstable = f"not stored: {exc}"
        seconds = time.perf_counter() - start
        holder = None
        if cacheable and not unstable:
            if observed:
                entry_key = observed_index.variant_key(node.key, observed)
            holder, stored = _store(node, store, output, upstream_output, upstream_holder, seconds, writes, lease,
                                    entry_key, observed)
            lease = None  # the write releases it
            if observed and not stored.startswith("skipped"):
                observed_index.add_variant(store, node.key, entry_key, observed)
    finally:
        if lease is not None:
            lease.release()
    output = _merge(node, upstream_output, output)
    status = ("forced" if node.force else "miss") if cacheable and not unstable else "uncached"
    if not cacheable:
        reason = unkeyed_upstream or node.unhashable_reason or "no store"
    else:
        reason = "; ".join(r for r in (unstable, continued, *changes[:1]) if r)
    return output, holder, StageRecord(node.name, node.label, entry_key if cacheable and not unstable else None, status,
                                       time.perf_counter() - start, reason=reason, stored=stored,
                                       static_key=static_key, observed=observed,
                                       lineage=observed_index.lineage(observed, upstream_lineages))


def _recording(node, store):
    """The :class:`Recording` of a node's run: the store's folder and what the static key covers left out."""
    observe = getattr(node, "observe", None) or {}
    local = getattr(store, "_base", None) if getattr(store, "_local", False) else None
    return Recording(exclude=(local,) if local else (), static_modules=observe.get("modules", ()),
                     static_libraries=observe.get("libraries", ()),
                     all_user_modules=bool(observe.get("all_user_modules")))


def _hit(node, store, upstream_output, upstream_holder, start, static_key, upstream_lineages, reason="",
         changes=None):
    """``(output, holder, record)`` of the node's stored entry, or None when there is none.

    The entry under the node's key comes first; then the newest variant whose recorded inputs hold
    (``changes`` receives, for each variant passed over, what changed).
    """
    known = (upstream_holder, upstream_output.train_data) if upstream_holder is not None else None
    key, observed = node.key, []
    loaded = load_output(store, key, known_data=known)
    if loaded is None:
        key, observed, passed = observed_index.matching_variant(store, node.key)
        if changes is not None:
            changes.extend(f"an input changed since it was stored: {c}" for c in passed)
        loaded = load_output(store, key, known_data=known) if key is not None else None
    if loaded is None:
        return None
    output, holder = loaded
    output = _merge(node, upstream_output, output)
    return output, holder, StageRecord(node.name, node.label, key, "hit", time.perf_counter() - start,
                                       reason=reason, static_key=static_key, observed=observed or [],
                                       lineage=observed_index.lineage(observed, upstream_lineages))


def _store(node, store, output, upstream_output, upstream_holder, seconds, writes, lease, key, observed):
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
    files, decision = policy.decide(store, files, seconds, time.perf_counter() - t - (import_seconds() - imports))
    if files is None:
        if lease is not None:
            lease.release()
        return (upstream_holder if passthrough else None), decision
    meta = {"stage": node.label, "seconds": seconds, "pipeline": getattr(node, "pipeline", ""), "refs": refs,
            "stored": decision}
    if observed:
        meta.update(base=node.key, observed=observed)
    (writes if writes is not None else PendingWrites(background=False)).put(store, key, files, meta, lease)
    return holder, decision


def _call_stage(node, params, data, env, recording=None):
    """Run the stage (its reads recorded by ``recording``, global generators seeded from its seed); a
    dataset error or a read of a param the stage was not given names the block."""
    block = node.block_name
    try:
        with seeded_global_generators(node.seed):
            if recording is None:
                return node.fn(params, data, env, node.seed)
            with recording:
                return node.fn(params, data, env, node.seed)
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


def _merge(node, upstream_output, output):
    if node.merge_into_upstream and upstream_output is not None:
        return upstream_output.replace(policy_eval=output.policy_eval)
    return output
