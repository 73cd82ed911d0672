"""One node of a plan, run or loaded: :func:`execute_node` and the :class:`StageRecord` it returns.

A hit loads the node's entry from the store; a miss takes the key's lease (so concurrent runs compute it
once, see :mod:`arlo_dag.engine.lease`), runs the stage, and hands the serialised output to the run's
background writes (:mod:`arlo_dag.engine.writer`) after the store policy decided whether it is worth
storing (:mod:`arlo_dag.engine.store_policy`).
"""

import time
from dataclasses import asdict, dataclass

from arlo_dag.core.errors import ArloValueError, DataSetError, StageError
from arlo_dag.engine import continuation
from arlo_dag.engine.lease import acquire as acquire_lease
from arlo_dag.engine.lease import wait_released
from arlo_dag.engine.output import BlockOutput
from arlo_dag.engine.outputs_io import load_output, serialise_output
from arlo_dag.engine.store_policy import DEFAULT_POLICY
from arlo_dag.engine.writer import PendingWrites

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
    """

    name: str
    label: str
    key: object
    status: str
    seconds: float
    reason: str = ""
    stored: str = ""

    def as_dict(self):
        return asdict(self)


def _inputs(node, upstream_output, source):
    if upstream_output is None:
        return source.train_data, source.env
    return upstream_output.train_data, upstream_output.env


def execute_node(node, upstream, source, store, inputs=None, writes=None):
    """Run (or load) one node.

    Args:
        node (StageNode): the node.
        upstream (tuple, None): ``(BlockOutput, data_holder_key, ...)`` of the upstream node.
        source (Source): the plan's inputs (used when the node has no upstream).
        store (Store, None): the cache; None runs without one.
        inputs (dict, None): ``{local_name: (BlockOutput, ...)}`` of the node's further inputs
            (``node.inputs``); the stage gets ``params['inputs'] = {local_name: BlockOutput}``.
        writes (PendingWrites, None): where the output's entry is written (in the background, see
            :mod:`arlo_dag.engine.writer`); None writes it before returning.

    On a miss the node takes the store's lease of its key (:mod:`arlo_dag.engine.lease`): when another
    run is computing the same key, it waits for that entry and loads it instead of computing.  Whether
    the output is stored whole, compressed or skipped is decided by
    :class:`~arlo_dag.engine.store_policy.StorePolicy` and recorded in ``StageRecord.stored``.

    Returns:
        tuple: ``(BlockOutput, data_holder_key, StageRecord)``.

    Raises:
        StageError: when the stage returns something that is not a BlockOutput; any exception of
            the stage itself propagates unchanged, and nothing is stored.
    """
    start = time.perf_counter()
    upstream_output, upstream_holder = (upstream[0], upstream[1]) if upstream is not None else (None, None)
    cacheable = store is not None and node.key is not None
    lease = None
    if cacheable and not node.force:
        hit = _hit(node, store, upstream_output, upstream_holder, start)
        if hit is not None:
            return hit
        lease = acquire_lease(store, node.key)
        if lease is None:  # another run is computing this very entry: wait for it
            waited = wait_released(store, node.key)
            hit = _hit(node, store, upstream_output, upstream_holder, start,
                       reason=f"computed meanwhile by another run (waited {waited:.2f} s)")
            if hit is not None:
                return hit
            lease = acquire_lease(store, node.key)  # None again: a third run started it; compute anyway
    stored = ""
    try:
        data, env = _inputs(node, upstream_output, source)
        params = dict(node.params)
        if node.inject_upstream:
            params["upstream"] = upstream_output
        if node.inputs:
            params["inputs"] = {name: (inputs or {})[name][0] for name in node.inputs}
        # issue 14: a budget node resumes from its family's largest stored point and offers its own
        continued = continuation.prepare(node, store if cacheable else None, params, writes)
        try:
            output = _call_stage(node, params, data, env)
        finally:
            continuation.finish(params)  # a stage stopped early (pruned) keeps the last point it reached
        if not isinstance(output, BlockOutput):
            raise StageError(f"Stage {node.label} returned {type(output).__name__}, expected a BlockOutput.")
        seconds = time.perf_counter() - start
        holder = None
        if cacheable:
            holder, stored = _store(node, store, output, upstream_output, upstream_holder, seconds, writes, lease)
            lease = None  # the write releases it
    finally:
        if lease is not None:
            lease.release()
    output = _merge(node, upstream_output, output)
    status = ("forced" if node.force else "miss") if cacheable else "uncached"
    return output, holder, StageRecord(node.name, node.label, node.key, status, time.perf_counter() - start,
                                       reason=continued if cacheable else (node.unhashable_reason or "no store"),
                                       stored=stored)


def _hit(node, store, upstream_output, upstream_holder, start, reason=""):
    """``(output, holder, record)`` of the node's stored entry, or None when there is none."""
    known = (upstream_holder, upstream_output.train_data) if upstream_holder is not None else None
    loaded = load_output(store, node.key, known_data=known)
    if loaded is None:
        return None
    output, holder = loaded
    output = _merge(node, upstream_output, output)
    return output, holder, StageRecord(node.name, node.label, node.key, "hit", time.perf_counter() - start,
                                       reason=reason)


def _store(node, store, output, upstream_output, upstream_holder, seconds, writes, lease):
    """Serialise ``output``, decide how (or whether) to store it, and hand it to ``writes``.

    Returns:
        tuple: ``(holder, decision)``: the key of the entry holding the output's dataset (None when the
        output is not stored and holds its own dataset) and the store policy's decision.
    """
    passthrough = upstream_output is not None and output.train_data is upstream_output.train_data
    if node.force:
        store.delete(node.key)  # replaced only now that the new output exists
    t = time.perf_counter()
    files, refs, holder = serialise_output(output, node.key, upstream_holder if passthrough else None)
    policy = getattr(store, "store_policy", None) or DEFAULT_POLICY
    files, decision = policy.decide(store, files, seconds, time.perf_counter() - t)
    if files is None:
        if lease is not None:
            lease.release()
        return (upstream_holder if passthrough else None), decision
    meta = {"stage": node.label, "seconds": seconds, "pipeline": getattr(node, "pipeline", ""), "refs": refs,
            "stored": decision}
    (writes if writes is not None else PendingWrites(background=False)).put(store, node.key, files, meta, lease)
    return holder, decision


def _call_stage(node, params, data, env):
    """Run the stage; a dataset error or a read of a param the stage was not given names the block."""
    block = node.block_name
    try:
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
