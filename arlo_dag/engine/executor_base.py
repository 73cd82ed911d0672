"""What every executor is: the :class:`Executor` protocol the engine calls, the :class:`RunResult` a run
returns, and what executors share (the uncached-stage warnings, the progress bar).

A new executor is one module: a class with ``run(plan, store, logger=None, progress=None) -> RunResult``,
``map(fn, *iterables)`` (the tuners' interface), ``close()`` and ``n_workers``, running each node through
:func:`~arlo_dag.engine.node_run.execute_node` with a
:class:`~arlo_dag.engine.stage_context.StageContext` of its services.
"""

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from arlo_dag.engine.stage_record import StageRecord

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.dag import Plan

__all__ = ["Executor", "RunResult", "warn_uncached", "progress_bar"]


@dataclass
class RunResult:
    """The outputs of a run (by node name), its records in plan order, and the final output.

    Attributes:
        outputs (dict): ``{node name: BlockOutput}``.
        records (list[StageRecord]): one per node, in plan order.
        output (BlockOutput, None): the plan's output node's (None for an empty plan).
    """

    outputs: "dict[str, Any]"  # strings: the hasher reads a dataclass's field types
    records: "list[StageRecord]"
    output: Any

    @property
    def hits(self) -> list[str]:
        """The names of the nodes loaded from the store."""
        return [r.name for r in self.records if r.status == "hit"]

    @property
    def misses(self) -> list[str]:
        """The names of the nodes that ran."""
        return [r.name for r in self.records if r.status != "hit"]


@runtime_checkable
class Executor(Protocol):
    """What carries a :class:`~arlo_dag.engine.dag.Plan` out (the surface the engine and the tuners call)."""

    @property
    def n_workers(self) -> int:
        """How many stages (or trials) it runs at once."""
        ...

    def run(self, plan: "Plan", store: "Store | None", logger: Any = None,
            progress: bool | None = None) -> RunResult:
        """Run ``plan`` against ``store`` (None: no cache).

        Args:
            plan (Plan): the compiled plan.
            store (Store, None): the cache.
            logger (Logger, None): where the uncached stages are warned about.
            progress (bool, None): show progress (None: the executor's own setting).

        Returns:
            RunResult: the outputs and records.
        """
        ...

    def map(self, fn: Callable[..., Any], *iterables: Iterable[Any]) -> list[Any]:
        """``[fn(*args) for args in zip(*iterables)]``, run where the executor runs things."""
        ...

    def close(self) -> None:
        """Release what the executor holds (a cluster, a client)."""
        ...


def warn_uncached(plan: "Plan", logger: Any) -> None:
    """Warn ``logger`` (when given) about each node of ``plan`` that has no key, with why.

    Args:
        plan (Plan): the plan.
        logger (Logger, None): the run owner's logger.
    """
    for node in plan.nodes:
        if node.key is None and logger is not None:
            logger.warning(f"Stage {node.label} is not cached: {node.unhashable_reason}.")


def progress_bar(total: int, show: bool, unit: str) -> Any:
    """A tqdm bar over ``total`` ``unit`` (None when ``show`` is false).

    Args:
        total (int): the number of steps.
        show (bool): whether to show it.
        unit (str): what a step is.

    Returns:
        tqdm, None: the bar.
    """
    if not show:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit=unit, leave=False, dynamic_ncols=True)
