"""Executors carry a :class:`~arlo_dag.engine.dag.Plan` out: :class:`SerialExecutor` in this process
(:mod:`arlo_dag.engine.executor_serial`), :class:`DaskExecutor` on a Dask cluster, a ``LocalCluster`` by
default or one at an address (:mod:`arlo_dag.engine.executor_dask`).  Both are :class:`Executor`\\ s (the
protocol of :mod:`arlo_dag.engine.executor_base`): a new executor is one module of its own.

Both run every node through :func:`~arlo_dag.engine.node_run.execute_node`: load the node's entry from
the store when it is there (a *hit*), else run the stage and store its output (a *miss*).  A node whose
params cannot be hashed runs uncached.  A stage that raises stores nothing; finished upstream entries
stay.  The serial executor writes each entry in the background while the next stage runs and waits
for the writes before it returns; a Dask stage task writes its entry before it returns, and tasks are
keyed by cache key so that concurrent runs on one cluster share identical stages.

This module is the executors' public face (the names below) and :func:`make_executor`, what the CLI
options ask for.
"""

from typing import Any

from arlo_dag.core.errors import ArloValueError
from arlo_dag.engine.executor_base import Executor, RunResult
from arlo_dag.engine.executor_dask import DaskExecutor, check_scheduler_address
from arlo_dag.engine.executor_serial import SerialExecutor
from arlo_dag.engine.node_run import StageRecord, execute_node

__all__ = ["Executor", "StageRecord", "RunResult", "SerialExecutor", "DaskExecutor", "execute_node", "make_executor",
           "check_scheduler_address", "check_workers"]


def check_workers(workers: Any) -> int | None:
    """Check a worker count.

    Args:
        workers (int, None): the count.

    Returns:
        int, None: ``workers``.

    Raises:
        ArloValueError: ``workers`` is neither None nor an int >= 1.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ArloValueError(f"'workers' must be an int >= 1 (1: run serially), got {workers!r}.")
    return workers


def make_executor(workers: int | None = None, scheduler: str | None = None, progress: bool = True,
                  cluster: Any = None) -> SerialExecutor | DaskExecutor:
    """The executor the CLI options ask for: Dask when ``cluster``, ``scheduler`` or ``workers`` > 1, else serial.

    Args:
        workers (int, None): LocalCluster worker processes (None or 1: serial).
        scheduler (str, None): the address of an existing scheduler (wins over ``workers``).
        progress (bool, True): progress bars of the serial executor.
        cluster (object, None): a ``distributed`` cluster object (or a ``Client``) to run on (wins over
            ``workers``; see :class:`DaskExecutor`).

    Returns:
        SerialExecutor, DaskExecutor: the executor.

    Raises:
        ArloValueError: ``workers`` not an int >= 1; a malformed ``scheduler`` address (both
            checked before anything starts); both ``cluster`` and ``scheduler``.
        SchedulerUnreachableError: no Dask scheduler answers at ``scheduler``.
    """
    check_workers(workers)
    if cluster is not None:
        if scheduler is not None:
            raise ArloValueError("Give a cluster object or a scheduler address, not both.")
        if hasattr(cluster, "submit") and hasattr(cluster, "nthreads"):  # a distributed.Client already
            return DaskExecutor(client=cluster)
        return DaskExecutor(cluster=cluster)
    if scheduler is not None:
        return DaskExecutor(address=scheduler)  # its connection checks the address before anything starts
    if workers is not None and workers > 1:
        return DaskExecutor(n_workers=workers)
    return SerialExecutor(progress=progress)
