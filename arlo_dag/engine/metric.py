"""The :class:`Metric` base, the :class:`SomeSpecificMetric` placeholder and the evaluation
stage that runs a metric on a block's output inside the DAG."""

import copy
from typing import TYPE_CHECKING, Any

import numpy as np

from arlo_dag.core.errors import ArloValueError, StageError
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.engine.dag import NodeSpec
from arlo_dag.engine.output import BlockOutput, stage

if TYPE_CHECKING:
    from arlo_dag.engine.block import Block
    from arlo_dag.engine.dag import PlanContext

__all__ = ["Metric", "SomeSpecificMetric", "evaluation_stage"]


def _check_n(value: object, what: str, owner: str, minimum: int = 1) -> int:
    """``value`` as an int, checked to be an int (not a bool) >= ``minimum`` (default 1).

    Raises:
        ArloValueError: naming ``owner`` and ``what``, when it is not.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ArloValueError(f"{owner}: '{what}' must be an int >= {minimum}, got {value!r}.")
    return int(value)


class Metric(AbstractUnit):
    """Base of every metric.

    Members:
        requires_dataset (bool), requires_env (bool): what :meth:`evaluate` needs.
        higher_is_better (bool): the direction tuners optimise.
        can_evaluate (bool, True): False for a placeholder (:class:`SomeSpecificMetric`): blocks and
            pipelines then fit without an evaluation node.
        eval_mean, eval_var (float, None): the last evaluation.

    Args:
        obj_name (str): the metric's name.
        seeder (int, 2), log_mode (str, 'console'), checkpoint_log_path (str, None), verbosity (int, 3),
            n_jobs (int, 1), job_type (str, 'process'): the :class:`AbstractUnit` arguments.
    """

    requires_dataset = False
    requires_env = False
    higher_is_better = True
    can_evaluate = True

    def __init__(self, obj_name: str, seeder: int = 2, log_mode: str = "console", checkpoint_log_path: str | None = None,
                 verbosity: int = 3, n_jobs: int = 1, job_type: str = "process") -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.eval_mean: float | None = None
        self.eval_var: float | None = None
        self.single_episode_evals: list[float] | None = None

    def evaluate(self, block_res: BlockOutput, block: "Block | None" = None, train_data: Any = None,
                 env: Any = None) -> float | None:
        """Evaluate ``block_res``; set ``eval_mean``/``eval_var`` and return ``eval_mean``.

        Args:
            block_res (BlockOutput): the output evaluated.
            block (Block, None): the block that made it.
            train_data (TabularDataSet, None), env (EnvSpec, None): the evaluation's inputs.

        Raises:
            NotImplementedError: in the base class.
        """
        raise NotImplementedError

    def which_one_is_better(self, block_1_eval: float, block_2_eval: float) -> int:
        """0 if the evaluation ``block_1_eval`` is better than ``block_2_eval`` (ties go to the first), else 1."""
        if self.higher_is_better:
            return 0 if block_1_eval >= block_2_eval else 1
        return 0 if block_1_eval <= block_2_eval else 1

    def improves_on(self, value: float, best: float | None) -> bool:
        """True when ``value`` is strictly better than ``best`` (or there is no ``best``: None).

        The tie-break of every "keep the best" loop: a tie keeps the earlier best.
        """
        return best is None or (self.which_one_is_better(value, best) == 0 and value != best)

    @property
    def direction(self) -> str:
        """'maximize' or 'minimize' (Optuna's words)."""
        return "maximize" if self.higher_is_better else "minimize"

    def config(self) -> dict[str, Any]:
        """The settings that determine this metric's result (part of cache keys)."""
        return {}

    def plan_nodes(self, ctx: "PlanContext", block: "Block | None" = None) -> list[NodeSpec]:
        """The nodes that evaluate ``block``'s output (see :mod:`arlo_dag.engine.dag`): by default one
        :func:`evaluation_stage` node reading that output; the last spec's output is the run's.

        Args:
            ctx (PlanContext): the run's pipeline type and what reaches the evaluation.
            block (Block, None): the block whose output is evaluated.
        """
        return [NodeSpec(name="", fn=evaluation_stage, params={"metric": self, "block": block}, seed=self.seeder,
                         owner=type(self), label=f"{type(self).__name__}({self.obj_name})", inject_upstream=True,
                         merge_into_upstream=True)]

    def check_block(self, block: "Block") -> None:
        """Raise before any learning when ``block`` (the model generation block whose output this metric
        will evaluate) cannot be evaluated by it.  The base accepts every block."""

    def __arlo_hash__(self) -> dict[str, Any]:
        return {"class": type(self), "seeder": self.seeder, "config": self.config()}

    def check_inputs(self, has_dataset: bool, has_env: bool, what: str = "metric") -> None:
        """Raise before work when the inputs this metric needs are missing.

        Args:
            has_dataset (bool), has_env (bool): whether the evaluated output will have them.
            what (str, 'metric'): what is being checked, for the message.

        Raises:
            ArloValueError: a required input is missing.
        """
        if self.requires_env and not has_env:
            raise ArloValueError(f"Metric '{self.obj_name}' ({type(self).__name__}) needs an environment, but the "
                                 f"{what} has none.")
        if self.requires_dataset and not has_dataset:
            raise ArloValueError(f"Metric '{self.obj_name}' ({type(self).__name__}) needs a dataset, but the "
                                 f"{what} has none.")


class SomeSpecificMetric(Metric):
    """A placeholder metric for blocks that need none; evaluating with it is an error
    (``can_evaluate`` is False: nothing plans an evaluation with it)."""

    can_evaluate = False

    def evaluate(self, block_res: BlockOutput, block: "Block | None" = None, train_data: Any = None,
                 env: Any = None) -> float | None:
        """Never: a placeholder evaluates nothing.

        Raises:
            ArloValueError: always.
        """
        raise ArloValueError(f"'{self.obj_name}' is a SomeSpecificMetric placeholder: it cannot evaluate anything.")


@stage(version="1")
def evaluation_stage(params: dict[str, Any], data: Any, env: Any, seed: int) -> BlockOutput:
    """Evaluate the upstream block output with ``params['metric']`` (the DAG's evaluation node).

    ``params['upstream']`` is the output being evaluated; ``params['block']`` the block that made it
    (given to :meth:`Metric.evaluate`; a metric that relearns the block contributes its own nodes
    instead, see :meth:`Metric.plan_nodes`).
    """
    metric = copy.deepcopy(params["metric"])
    upstream = params["upstream"]
    metric.set_local_prng(seed)
    mean = metric.evaluate(block_res=upstream, block=params.get("block"), train_data=data, env=env)
    if mean is None or not np.isfinite(mean):
        raise StageError(f"Metric '{metric.obj_name}' returned a non-finite evaluation ({mean!r}).")
    evaluation = {"eval_mean": float(mean), "eval_var": float(metric.eval_var if metric.eval_var is not None else 0.0),
                  "per_episode": list(getattr(metric, "single_episode_evals", None) or [])}
    return BlockOutput(obj_name=f"{metric.obj_name}_evaluation", policy_eval=evaluation)


