"""What automatic blocks are made of: the default tuners (from :mod:`arlo_dag.blocks.registry`),
tuning one tuner, keeping the best, relearning it, and the two stages an automatic block contributes
to a plan (see
:meth:`arlo_dag.tuners.automatic.AutoModelGeneration.plan_nodes`):

- :func:`tuner_stage`, one node per tuner: it tunes that tuner on the entering data / environment
  (serially, without the store: a stage may itself run on a Dask worker) and outputs its best agent
  and score, or why it was skipped or failed;
- :func:`selection_stage`, the block's output: it keeps the best agent of the tuner nodes (its
  ``inputs``) with :meth:`Metric.improves_on` (a tie keeps the earlier tuner) and relearns it on
  the entering data / environment.
"""

import copy
from collections.abc import Callable, Iterable
from typing import Any

from arlo_dag.blocks.kinds import FeatureEngineering
from arlo_dag.blocks.pipeline import RLPipeline
from arlo_dag.blocks.registry import default_tuner_factory, default_tuner_kind
from arlo_dag.core.errors import ArloError, ArloTypeError, StageError
from arlo_dag.engine.executor import SerialExecutor
from arlo_dag.engine.metric import Metric
from arlo_dag.engine.output import BlockOutput, stage
from arlo_dag.engine.run import run_blocks
from arlo_dag.tuners.base import Tuner

__all__ = ["automatic_model_generation_default", "default_tuners", "TunerOutcome", "check_tuned_block", "run_tuner",
           "select_best", "log_outcomes", "feature_block_of", "relearn", "tuner_stage", "selection_stage",
           "MODEL_GENERATION", "FEATURE_ENGINEERING"]

MODEL_GENERATION = "model_generation"
FEATURE_ENGINEERING = "feature_engineering"


def automatic_model_generation_default(train_data: Any = None, env: Any = None, online: bool | None = None,
                                       seeder: int = 2, logger: Any = None, n_agents: int = 10,
                                       n_generations: int = 10) -> dict[str, Tuner]:
    """The default tuner dictionary of the automatic model generation (as in the ARLO reference) for the
    problem at hand, built by the factory the block library registered for its kind
    (:mod:`arlo_dag.blocks.registry`; ``stages`` registers FQI / DiscountedReward or TDError / PPO with
    genetic tuners): 'online', 'offline_env' (offline with an ``env``) or 'offline_dataset'.

    Args:
        train_data, env: the problem's inputs (only whether they are given matters).
        online (bool, None): the problem is online; None: when no ``train_data`` is given.
        seeder (int, 2), logger (None or an object with ``info``): passed to the factory.
        n_agents, n_generations (int, 10): for the genetic tuners (ARLO's class defaults, 10 and 100,
            are hours of work).

    Returns:
        dict: ``{name: Tuner}`` (empty, with a log line, when no library registered this kind).

    Raises:
        ArloTypeError: the registered factory returned something other than a dict of Tuners.
    """
    if online is None:
        online = train_data is None
    return default_tuners(online, env is not None, seeder=seeder, logger=logger, n_agents=n_agents,
                          n_generations=n_generations)


def default_tuners(online: bool, has_env: bool, seeder: int = 2, logger: Any = None, n_agents: int = 10,
                   n_generations: int = 10) -> dict[str, Tuner]:
    """:func:`automatic_model_generation_default` for a problem described by two flags.

    Args:
        online (bool): the problem is online; has_env (bool): an environment is given.
        seeder, logger, n_agents, n_generations: as :func:`automatic_model_generation_default` takes them.

    Raises:
        ArloTypeError: the registered factory returned something other than a dict of Tuners.
    """
    kind = default_tuner_kind(online, has_env)
    factory = default_tuner_factory(kind)
    if factory is None:
        if logger is not None:
            logger.info(f"no default tuners are registered for '{kind}' problems (import the block library, e.g. "
                        "`import stages`).")
        return {}
    tuners = factory(seeder=seeder, n_agents=n_agents, n_generations=n_generations, logger=logger)
    if not isinstance(tuners, dict) or not all(isinstance(t, Tuner) for t in tuners.values()):
        raise ArloTypeError(f"the default tuner factory registered for '{kind}' returned {tuners!r:.80}; expected "
                            "a dict {name: Tuner}.")
    return dict(tuners)


class TunerOutcome:
    """What tuning one tuner gave: ``agent`` and ``agent_eval`` (None when it did not succeed), else
    ``skipped`` (why the tuner does not fit the problem) or ``failed`` (the error while tuning).

    Args:
        name (str): the tuner's name in the dictionary.
        agent (Block, None), agent_eval (float, None): the best agent and its tuning score.
        skipped (str, ''), failed (str, ''): why there is none.
    """

    def __init__(self, name: str, agent: Any = None, agent_eval: float | None = None, skipped: str = "",
                 failed: str = "") -> None:
        self.name, self.agent, self.agent_eval, self.skipped, self.failed = name, agent, agent_eval, skipped, failed

    @property
    def succeeded(self) -> bool:
        """True when the tuning gave an agent."""
        return self.agent is not None

    def explain(self) -> str:
        """One line: the score, or why there is none."""
        if self.succeeded:
            return f"tuner '{self.name}': {self.agent_eval:.6g}"
        return f"tuner '{self.name}' " + (f"skipped: {self.skipped}" if self.skipped else f"failed: {self.failed}")


def check_tuned_block(block: Any, train_data: Any, env: Any, pipeline_type: str) -> None:
    """Check a tuner's block on the problem as a step of a ``pipeline_type`` run (a pipeline checks its own rules).

    Raises:
        ArloError: the block does not fit (the tuner is then skipped).
    """
    if isinstance(block, RLPipeline):
        block.pre_learn_check(train_data=train_data, env=env)
    else:
        block.in_pipeline(pipeline_type).pre_learn_check(train_data=train_data, env=env)


def run_tuner(name: str, tuner: Tuner, train_data: Any, env: Any, check: Callable[[Tuner], Any], store: Any = None,
              executor: Any = None) -> TunerOutcome:
    """Tune ``tuner`` on the problem unless it does not fit it.

    Args:
        name (str): the tuner's name in the dictionary; tuner (Tuner): the tuner;
        train_data, env: the problem's inputs.
        check (callable): ``check(tuner)`` raises ArloError when the tuner's block does not fit.
        store (Store, str, None, False), executor (None): where the trials cache and run.

    Returns:
        TunerOutcome: a failure of the tuning (an ArloError) is recorded there, not raised.
    """
    if not tuner.is_metric_consistent_with_input_loader():
        return TunerOutcome(name, skipped="its metric and input loader are not consistent")
    try:
        check(tuner)
    except ArloError as exc:  # the tuner's block does not fit this problem: skip it, as ARLO does
        return TunerOutcome(name, skipped=str(exc))
    try:
        agent, agent_eval = tuner.tune(train_data=train_data, env=env, executor=executor, store=store)
    except ArloError as exc:
        return TunerOutcome(name, failed=f"{type(exc).__name__}: {exc}")
    if agent is None:
        return TunerOutcome(name, skipped="it found no working configuration")
    return TunerOutcome(name, agent=agent, agent_eval=agent_eval)


def select_best(metric: Metric, outcomes: Iterable[TunerOutcome]) -> TunerOutcome | None:
    """The best successful :class:`TunerOutcome` by ``metric`` (None when none succeeded); a tie keeps the earlier."""
    best = None
    for outcome in outcomes:
        # a succeeded outcome has a score (agent_eval is a float)
        if outcome.succeeded and metric.improves_on(outcome.agent_eval,  # type: ignore[arg-type]
                                                    None if best is None else best.agent_eval):
            best = outcome
    return best


def log_outcomes(logger: Any, owner: str, outcomes: Iterable[TunerOutcome]) -> None:
    """Say what each tuner gave: skips at info, failures at error level."""
    for outcome in outcomes:
        if outcome.failed:
            logger.error(f"{owner}: {outcome.explain()}")
        elif not outcome.succeeded:
            logger.info(f"{owner}: {outcome.explain()}")


def feature_block_of(block: Any) -> FeatureEngineering | None:
    """The FeatureEngineering block a tuner of an AutoFeatureEngineering tunes: the block itself, or the
    first block of a pipeline (None when there is none)."""
    if isinstance(block, FeatureEngineering):
        return block
    blocks = getattr(block, "list_of_block_objects", None)
    if blocks and isinstance(blocks[0], FeatureEngineering):
        return blocks[0]
    return None


def relearn(kind: str, agent: Any, metric: Metric, train_data: Any, env: Any, store: Any = False,
            pipeline_type: str | None = None, evaluate: bool = True) -> BlockOutput:
    """Learn the best agent again on the original input (for a feature engineering: its FE block).

    Args:
        kind (str): 'model_generation' or 'feature_engineering'.
        agent (Block): the best agent (a pipeline, for a feature engineering tuned through one).
        metric (Metric): the automatic block's: a relearnt model generation block's metric.
        train_data, env: the original input.
        store (Store, str, None, False): the cache of the relearning (default False: none).
        pipeline_type (str, None): the run's type (inside a plan; standalone: from the inputs).
        evaluate (bool, True): learn as the block's own ``learn()`` does (a model generation is then
            evaluated with ``metric`` when the inputs allow); False: only learn (a plan evaluates).

    Returns:
        BlockOutput: the relearnt block's output.
    """
    if kind == FEATURE_ENGINEERING:
        block: Any = copy.deepcopy(feature_block_of(agent))  # a tuner of this kind always has one
    else:
        block = copy.deepcopy(agent)
        block.set_metric(copy.deepcopy(metric))
    if evaluate:
        return block.learn(train_data=train_data, env=env, store=store, progress=False)
    return run_blocks([block], train_data=train_data, env=env, store=store, executor=SerialExecutor(progress=False),
                      pipeline_type=pipeline_type).output


@stage(version="1")
def tuner_stage(params: dict[str, Any], data: Any, env: Any, seed: int) -> BlockOutput:
    """Tune ``params['tuner']`` (a copy) on ``data`` / ``env``; the output's extras hold its outcome:
    ``tuner_name``, ``agent``, ``agent_eval``, ``skipped``, ``failed``."""
    tuner = copy.deepcopy(params["tuner"])
    pipeline_type = params["pipeline_type"]
    outcome = run_tuner(params["tuner_name"], tuner, data, env,
                        lambda t: check_tuned_block(t.block_to_opt, data, env, pipeline_type), store=False,
                        executor=SerialExecutor(progress=False))
    return BlockOutput(obj_name=f"{params['block_obj_name']}_{params['tuner_name']}", extras={
        "tuner_name": outcome.name, "agent": outcome.agent, "agent_eval": outcome.agent_eval,
        "skipped": outcome.skipped, "failed": outcome.failed})


@stage(version="1")
def selection_stage(params: dict[str, Any], data: Any, env: Any, seed: int) -> BlockOutput:
    """Keep the best agent of the tuner nodes (``params['inputs']``, in tuner order) by ``params['metric']``
    and relearn it on ``data`` / ``env``; the output's extras add ``best_tuner_name``,
    ``best_tuned_block``, ``best_tuned_eval``.

    Raises:
        StageError: no tuner was tuned successfully (the message says what each gave).
    """
    outcomes = [TunerOutcome(o.extras["tuner_name"], o.extras["agent"], o.extras["agent_eval"], o.extras["skipped"],
                             o.extras["failed"]) for o in params["inputs"].values()]
    best = select_best(params["metric"], outcomes)
    if best is None:
        raise StageError(f"{params['owner']}: no tuner was tuned successfully ("
                         + "; ".join(o.explain() for o in outcomes) + ").")
    out = relearn(params["kind"], best.agent, params["metric"], data, env, store=False,
                  pipeline_type=params["pipeline_type"], evaluate=False)
    return out.replace(obj_name=params["block_obj_name"], extras={
        **out.extras, "best_tuner_name": best.name, "best_tuned_block": best.agent, "best_tuned_eval": best.agent_eval,
        "tuner_outcomes": [o.explain() for o in outcomes]})
