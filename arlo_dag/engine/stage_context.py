"""The runtime services a stage gets beside its params: :class:`StageContext`.

A stage function is ``fn(params, data, env, seed)``; one that declares a ``context`` parameter
(``fn(params, data, env, seed, context=None)``) is also given the :class:`StageContext` of its run, by
keyword (:func:`accepts_context` reads the signature once per function).  Params hold plain, hashed
values (and, added after keying, the upstream outputs ``params['upstream']`` / ``params['inputs']``);
they never hold a service, so a node's key does not depend on the store, the executor or the logger.

The context holds the run's store, executor, progress setting and logger, and the budget continuation
of the node (:mod:`arlo_dag.engine.continuation`): the point to resume from and the sink of the points
the stage offers.  Stages stay pure: they read ``context.resume_point()`` and offer their state with
``context.offer_point(value, state)``; the engine, not the stage, writes.
"""

import inspect
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from arlo_dag.core.session import current_session

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.executor_base import Executor
    from arlo_dag.engine.point_index import ResumePoint
    from arlo_dag.engine.point_sink import PointSink

__all__ = ["StageContext", "accepts_context", "CONTEXT_PARAMETER"]

CONTEXT_PARAMETER = "context"
"""The name of the parameter through which a stage function asks for its :class:`StageContext`."""

_ACCEPTS = current_session().memo("engine.stage_context.accepts", kind="cache")  # stage function -> bool


@dataclass(frozen=True)
class StageContext:
    """The runtime services of one stage run (never part of its key).

    Attributes:
        store (Store, None): the run's store (None: the run has none).
        executor (Executor, None): the executor running the plan (None on a Dask worker, or outside a run).
        progress (bool): whether the run shows progress bars.
        logger (Logger, None): the run owner's logger (None on a Dask worker, or when the run has no owner).
        resume_from (ResumePoint, None): the stored budget point the stage continues from (None: from scratch).
        checkpoint (PointSink, None): where the budget points the stage offers go (None: a node without a
            budget, without a store, or uncached).
    """

    store: "Store | None" = None
    executor: "Executor | None" = None
    progress: bool = False
    logger: Any = None
    resume_from: "ResumePoint | None" = None
    checkpoint: "PointSink | None" = None

    def resume_point(self) -> "ResumePoint | None":
        """The :class:`~arlo_dag.engine.point_index.ResumePoint` the stage resumes from, or None (start from
        scratch)."""
        return self.resume_from

    def point_wanted(self, value: int) -> bool:
        """Whether the engine would store a point offered at ``value`` now.

        False without a checkpoint (no store, no budget), with continuation turned off, when the store holds
        it already or when it is not worth its write.  A stage may ask before building a state that only the
        point needs (FQI's targets after its last iteration), and then offer ``None`` instead: the offer is
        still counted.

        Args:
            value (int): the budget value.

        Returns:
            bool: a point offered at ``value`` now would be serialised.
        """
        return self.checkpoint is not None and self.checkpoint.wants(value)

    def offer_point(self, value: int, state: Any) -> None:
        """Hand the engine the stage's ``state`` at budget ``value`` (a no-op without a checkpoint).

        The state is serialised at once; it must be what :meth:`resume_point` gives back to continue from
        ``value``.

        Args:
            value (int): the budget value the state is at.
            state: the state (a dict, possibly with :func:`~arlo_dag.engine.point_index.itemised` lists, or
                an :func:`~arlo_dag.engine.point_index.onward` one; None: count the offer, store nothing).
        """
        if self.checkpoint is not None:
            self.checkpoint(value, state)


def accepts_context(fn: Any) -> bool:
    """Whether the stage function ``fn`` declares a ``context`` parameter (read once per function).

    Args:
        fn (callable): the stage function.

    Returns:
        bool: True when ``fn`` takes a parameter named ``context`` (positional or keyword).
    """
    try:
        return bool(_ACCEPTS[fn])
    except (KeyError, TypeError):
        pass
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):  # a builtin or C callable without a signature
        accepts = False
    else:
        found = params.get(CONTEXT_PARAMETER)
        accepts = found is not None and found.kind is not inspect.Parameter.POSITIONAL_ONLY
    try:
        _ACCEPTS[fn] = accepts
    except TypeError:  # an unhashable callable: inspected each time
        pass
    return accepts
