"""The serial executor: a plan's nodes one after another in this process."""

from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

from arlo_dag.engine.executor_base import RunResult, progress_bar, warn_uncached
from arlo_dag.engine.node_run import NodeResult, execute_node
from arlo_dag.engine.stage_context import StageContext
from arlo_dag.engine.writer import PendingWrites

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.dag import Plan

__all__ = ["SerialExecutor"]


class SerialExecutor:
    """Run a plan's nodes one after another in this process.

    Each entry is written in the background while the next stage runs; the run waits for the writes
    before it returns.  A stage that raises stores nothing; the finished upstream entries stay.

    Args:
        progress (bool, True): show a progress bar over the stages.
    """

    n_workers = 1

    def __init__(self, progress: bool = True) -> None:
        self.progress = progress

    def run(self, plan: "Plan", store: "Store | None", logger: Any = None,
            progress: bool | None = None) -> RunResult:
        """Run ``plan`` against ``store`` (None: no cache).

        Args:
            plan (Plan): the plan.
            store (Store, None): the cache.
            logger (Logger, None): warned about each uncached stage; in the stages' context.
            progress (bool, None): show a progress bar (None: the executor's ``progress``).

        Returns:
            RunResult: the outputs and records.

        Raises:
            what a stage raises (after the finished entries are written).
        """
        warn_uncached(plan, logger)
        show = self.progress if progress is None else progress
        context = StageContext(store=store, executor=self, progress=bool(show), logger=logger)
        outputs: dict[str, Any] = {}
        records = []
        results: dict[str | None, NodeResult] = {}
        bar = progress_bar(len(plan.nodes), bool(show), "stages")
        writes = PendingWrites()  # each entry is written while the next stage runs
        try:
            for node in plan.nodes:
                if bar is not None:
                    bar.set_postfix_str(node.label)
                up = results.get(node.upstream)
                ins = {k: results[v] for k, v in node.inputs.items()}
                output, holder, record = execute_node(node, up, plan.source, store, ins, writes=writes,
                                                      context=context)
                results[node.name] = (output, holder, record)
                outputs[node.name] = output
                records.append(record)
                if bar is not None:
                    bar.update(1)
        except BaseException:
            writes.wait(raise_errors=False)  # the finished upstream entries stay; the stage's error is raised
            raise
        finally:
            if bar is not None:
                bar.close()
        writes.wait()
        return RunResult(outputs=outputs, records=records,
                         output=outputs[str(plan.output)] if plan.nodes else None)

    def map(self, fn: Callable[..., Any], *iterables: Iterable[Any]) -> list[Any]:
        """``[fn(*args) for args in zip(*iterables)]`` (the tuners' interface)."""
        return [fn(*args) for args in zip(*iterables)]

    def close(self) -> None:
        """Nothing to release."""
