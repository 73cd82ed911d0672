"""The engine's entry point: check a chain of blocks, compile it to a plan and run it on an executor
with a store (:func:`run_blocks`, the shared engine behind every ``learn()``)."""

import os
from collections.abc import Iterable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.spaces import is_discrete
from arlo_dag.engine.cache import DEFAULT_CACHE_DIR, Store
from arlo_dag.engine.dag import Plan, Source, compile_plan, force_stages
from arlo_dag.engine.executor_serial import SerialExecutor
from arlo_dag.engine.explain import record_plan
from arlo_dag.engine.output import PIPELINE_TYPES
from arlo_dag.units.dataset import BaseDataSet
from arlo_dag.units.environment import as_env_spec, env_info

if TYPE_CHECKING:
    from arlo_dag.engine.executor_base import Executor, RunResult

__all__ = ["resolve_store", "plan_blocks", "run_blocks", "infer_pipeline_type"]


def resolve_store(store: Any) -> Store | None:
    """The store a run uses.

    Args:
        store (Store, str, None, False): a Store, a path/URL, None (``$ARLO_DAG_CACHE`` or ``.arlo_cache``)
            or False (none).

    Returns:
        Store, None: the store (None: run without one).
    """
    if store is False:
        return None
    if store is None:
        return Store(os.environ.get("ARLO_DAG_CACHE", DEFAULT_CACHE_DIR))
    return store if isinstance(store, Store) else Store(store)


def plan_blocks(blocks: Sequence[Any], train_data: Any = None, env: Any = None, eval_metric: Any = None,
                owner: Any = None, pipeline_type: str | None = None) -> Plan:
    """Check a chain of blocks on its inputs (before any work) and compile it to a :class:`Plan`.

    Args:
        blocks (list[Block]): the chain, in order.
        train_data (BaseDataSet, None), env (environment, EnvSpec, None): the run's inputs.
        eval_metric (Metric, None): evaluates the last block's output when given.
        owner (Unit, None): the pipeline (or block) run: named in the checks' messages.
        pipeline_type (str, None): 'online' or 'offline', passed to every block (each is checked and
            planned as :meth:`Block.in_pipeline` of it; the blocks themselves are not changed);
            None: :func:`infer_pipeline_type`.

    Raises:
        ArloTypeError, CapabilityError, PipelineConsistencyError, ArloValueError: bad input.

    Returns:
        Plan: the compiled plan.
    """
    env_spec = as_env_spec(env)
    if train_data is not None and not isinstance(train_data, BaseDataSet):
        raise ArloTypeError(f"'train_data' must be a TabularDataSet, got {type(train_data).__name__}.")
    if pipeline_type is not None and pipeline_type not in PIPELINE_TYPES:
        raise ArloValueError(f"'pipeline_type' must be one of {PIPELINE_TYPES}, got {pipeline_type!r}.")
    pipeline_type = pipeline_type or infer_pipeline_type(blocks, train_data)
    bound = [b.in_pipeline(pipeline_type) for b in blocks]
    _check_chain(bound, train_data, env_spec)
    if eval_metric is not None:
        generates = any(b.generates_data for b in bound)
        eval_metric.check_inputs(has_dataset=train_data is not None or generates, has_env=env_spec is not None,
                                 what=f"run of '{getattr(owner, 'obj_name', '')}'")
        if bound and hasattr(eval_metric, "check_block"):
            eval_metric.check_block(bound[-1])
    return compile_plan(bound, Source.of(train_data, env_spec), eval_metric=eval_metric, pipeline_type=pipeline_type)


def infer_pipeline_type(blocks: Sequence[Any], train_data: Any = None) -> str:
    """The pipeline type of a run of ``blocks`` that names none.

    The type the blocks were bound to (:meth:`Block.in_pipeline`) when they agree on one; else the
    one type all of them work on; else 'offline' when a dataset is given and 'online' otherwise
    (the checks then say which block does not fit).

    Args:
        blocks (list[Block]): the chain.
        train_data (BaseDataSet, None): the run's dataset.

    Returns:
        str: 'online' or 'offline'.
    """
    bound = {b.bound_pipeline_type for b in blocks} - {None}
    if len(bound) == 1:
        return str(bound.pop())
    works = [t for t in PIPELINE_TYPES if all(getattr(b.capabilities, t) for b in blocks)]
    if len(works) == 1:
        return works[0]
    return "offline" if train_data is not None else "online"


def run_blocks(blocks: Sequence[Any], train_data: Any = None, env: Any = None, eval_metric: Any = None,
               store: Any = None, executor: "Executor | None" = None, progress: bool = False, owner: Any = None,
               recompute: Iterable[str] = (), pipeline_type: str | None = None) -> "RunResult":
    """Check, compile and run a chain of blocks; the shared engine behind every ``learn()``.

    Args:
        blocks, train_data, env, eval_metric, owner: as :func:`plan_blocks` takes them.
        store (Store, str, None, False): the cache (see :func:`resolve_store`).
        executor (Executor, None): what runs the plan (default: a :class:`SerialExecutor`).
        progress (bool, False): show progress bars.
        recompute (list[str], ()): stages (block names) to run again even when stored, with all
            that is downstream of them (the CLI's ``--recompute``).
        pipeline_type (str, None): the run's type, passed to the blocks (see :func:`plan_blocks`).

    Returns:
        RunResult: outputs by node, per-stage records, and the final output (with ``policy_eval``
        when ``eval_metric`` is given).

    Raises:
        what :func:`plan_blocks` raises; ArloValueError: a ``recompute`` name matches no stage; a read-only
        store (before the first stage runs); what a stage raises.
    """
    plan = plan_blocks(blocks, train_data=train_data, env=env, eval_metric=eval_metric, owner=owner,
                       pipeline_type=pipeline_type)
    if recompute:
        plan = force_stages(plan, recompute)
    executor = executor or SerialExecutor(progress=progress)
    logger = getattr(owner, "logger", None)
    store = resolve_store(store)
    if store is not None:
        store.check_writable()  # a read-only store fails here, before the first stage runs
        plan_name = getattr(owner, "obj_name", None) or "blocks"
        plan = plan.with_nodes(lambda n: replace(n, pipeline=plan_name))  # in each entry's metadata (``cache ls``)
        record_plan(store, plan_name, plan)
    result = executor.run(plan, store, logger=logger, progress=progress)
    for block, name in zip(blocks, plan.block_outputs):
        block.is_learn_successful = True
        block.take_output(result.outputs[name])
    if owner is not None:
        owner.last_run = result
        owner.is_learn_successful = True
        if result.output is not None and result.output.policy_eval is not None:
            owner.block_eval = result.output.policy_eval["eval_mean"]
    return result


def _check_chain(blocks: Sequence[Any], train_data: Any, env_spec: Any) -> None:
    """Run every block's ``pre_learn_check`` on the inputs it will see (spaces carried along)."""
    data, env = train_data, env_spec
    for block in blocks:
        block.pre_learn_check(train_data=data, env=env)
        if block.generates_data:
            data = _PendingData(env)


class _PendingData(BaseDataSet):
    """Stands for the dataset a data generation block will produce: it carries only the spaces."""

    def __init__(self, env: Any) -> None:
        info = env_info(env)
        super().__init__(observation_space=info.observation_space, action_space=info.action_space,
                         discrete_actions=is_discrete(info.action_space),
                         discrete_observations=is_discrete(info.observation_space), gamma=info.gamma,
                         horizon=info.horizon, obj_name="pending_dataset", verbosity=0)
