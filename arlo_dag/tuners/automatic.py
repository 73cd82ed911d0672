"""Automatic blocks: :class:`AutoModelGeneration`, :class:`AutoFeatureEngineering`, :class:`AutoRLPipeline`.

Each holds a ``tuner_blocks_dict`` (``{name: Tuner}``), runs every tuner that fits the problem
(skipping, with a log line, those whose block does not fit or whose metric and input loader do
not agree), keeps the best result according to its own ``eval_metric`` (:meth:`Metric.improves_on`:
a tie keeps the earlier tuner) and relearns the best block on the original input.
``is_parametrised`` is False: they are not tuned themselves, so they can sit inside a pipeline that
another tuner tunes.

Inside a pipeline, :class:`AutoModelGeneration` and :class:`AutoFeatureEngineering` are real nodes
(:meth:`AutoModelGeneration.plan_nodes`): one node per tuner (its trials run serially inside it,
without the store, whatever the tuner's ``n_jobs``) and a selection node that keeps the best and
relearns it; each is cached like any stage.  Standalone, their ``learn()`` sends the trials to the
executor given (none: each tuner's ``n_jobs``) and caches them through the store given.
"""

import copy
from typing import Any, Literal, overload

from arlo_dag.blocks.kinds import FeatureEngineering, ModelGeneration, kind_of
from arlo_dag.blocks.pipeline import RLPipeline
from arlo_dag.core.errors import ArloTypeError, ArloValueError, PipelineConsistencyError
from arlo_dag.engine.block import Block
from arlo_dag.engine.dag import NodeSpec
from arlo_dag.engine.metric import Metric
from arlo_dag.engine.output import BlockOutput, Capabilities
from arlo_dag.tuners.auto_nodes import (
    FEATURE_ENGINEERING,
    MODEL_GENERATION,
    TunerOutcome,
    automatic_model_generation_default,
    check_tuned_block,
    default_tuners,
    feature_block_of,
    log_outcomes,
    relearn,
    run_tuner,
    select_best,
    selection_stage,
    tuner_stage,
)
from arlo_dag.tuners.base import Tuner

__all__ = ["AutoModelGeneration", "AutoFeatureEngineering", "AutoRLPipeline", "automatic_model_generation_default"]

_ALL = Capabilities(online=True, offline=True, box_actions=True, discrete_actions=True, box_observations=True,
                    discrete_observations=True)


@overload
def _check_tuner_dict(owner: Any, tuner_blocks_dict: Any, allow_none: Literal[False]) -> dict[str, Tuner]: ...


@overload
def _check_tuner_dict(owner: Any, tuner_blocks_dict: Any, allow_none: bool) -> dict[str, Tuner] | None: ...


def _check_tuner_dict(owner: Any, tuner_blocks_dict: Any, allow_none: bool) -> dict[str, Tuner] | None:
    """A copy of ``tuner_blocks_dict`` checked to be a non-empty ``{name: Tuner}`` (None stays None when
    ``allow_none``).

    Raises:
        ArloValueError: None where it is not allowed.
        ArloTypeError: not a non-empty dict of Tuners.
    """
    if tuner_blocks_dict is None:
        if allow_none:
            return None
        raise ArloValueError(f"{type(owner).__name__} '{owner.obj_name}': 'tuner_blocks_dict' is required.")
    if not isinstance(tuner_blocks_dict, dict) or not tuner_blocks_dict:
        raise ArloTypeError(f"{type(owner).__name__} '{owner.obj_name}': 'tuner_blocks_dict' must be a non-empty dict "
                            "{name: Tuner}.")
    for name, tuner in tuner_blocks_dict.items():
        if not isinstance(tuner, Tuner):
            raise ArloTypeError(f"{type(owner).__name__} '{owner.obj_name}': entry {name!r} of 'tuner_blocks_dict' "
                                f"must be a Tuner, got {type(tuner).__name__}.")
    return dict(tuner_blocks_dict)


class _TunersOwnerMixin:
    """The parts every automatic block (AutoModelGeneration, AutoFeatureEngineering, AutoRLPipeline) shares."""

    # what the block class the mixin is combined with provides (declared for the type checker)
    obj_name: str
    logger: Any
    eval_metric: Metric
    verbosity: int
    seeder: int
    block_eval: Any
    is_learn_successful: bool

    def pre_learn_check(self, train_data: Any = None, env: Any = None) -> bool:
        """Always True (as in the ARLO reference): the tuners whose block does not fit the problem (for
        AutoRLPipeline: whose pipeline is of the other task type) are skipped in ``learn()``.  Restores
        ``tuner_blocks_dict`` to its copy upon instantiation (when there is one).

        Raises:
            ArloValueError: ``train_data`` and ``env`` both None.
        """
        if train_data is None and env is None:
            raise ArloValueError(f"{type(self).__name__} '{self.obj_name}': 'train_data' and 'env' cannot both be "
                                 "None.")
        saved = getattr(self, "tuner_blocks_dict_upon_instantiation", None)
        if saved is not None:
            self.tuner_blocks_dict = copy.deepcopy(saved)
        return True

    def update_verbosity(self, new_verbosity: int) -> None:
        """Set the verbosity of the block and of every tuner of its ``tuner_blocks_dict``."""
        super().update_verbosity(new_verbosity)  # type: ignore[misc]  # the block class's
        for tuner in (getattr(self, "tuner_blocks_dict", None) or {}).values():
            tuner.update_verbosity(new_verbosity)

    def analyse(self) -> None:
        """Not implemented (nor in the ARLO reference).

        Raises:
            NotImplementedError: always.
        """
        raise NotImplementedError("analyse() is not implemented in the reference either.")

    def _best_outcome(self, owner: str, outcomes: list[TunerOutcome]) -> TunerOutcome | None:
        """Log what each tuner gave and return the best outcome by ``eval_metric`` (None, said at error
        level, when no tuner succeeded)."""
        log_outcomes(self.logger, owner, outcomes)
        best = select_best(self.eval_metric, outcomes)
        if best is None:
            self.logger.error(f"{owner}: no tuner was tuned successfully.")
        return best

    def _relearn_best(self, owner: str, kind: str, best: TunerOutcome, train_data: Any, env: Any,
                      store: Any) -> BlockOutput:
        """Relearn ``best``'s agent on the original input (:func:`~arlo_dag.tuners.auto_nodes.relearn`), set
        ``block_eval`` (its evaluation, else its tuning score) and ``is_learn_successful``; return its output."""
        out = relearn(kind, best.agent, self.eval_metric, train_data, env, store=store)
        self.block_eval = best.agent_eval if out.policy_eval is None else out.policy_eval["eval_mean"]
        self.is_learn_successful = True
        self.logger.info(f"{owner}: best is tuner '{best.name}' ({best.agent_eval:.6g} while tuning).")
        return out


class _AutoBlockMixin(_TunersOwnerMixin):
    """The parts AutoModelGeneration and AutoFeatureEngineering share."""

    is_parametrised = False
    capabilities = _ALL
    tuner_blocks_dict: dict[str, Tuner] | None  # None: the default tuners of the problem (model generation)
    tuner_blocks_dict_upon_instantiation: dict[str, Tuner] | None
    _kind: str  # MODEL_GENERATION or FEATURE_ENGINEERING

    def get_params(self) -> dict[str, Tuner]:
        """A deep copy of ``tuner_blocks_dict`` ({} without one)."""
        return copy.deepcopy(getattr(self, "tuner_blocks_dict", None) or {})

    def _init_params(self, algo_params: Any) -> None:
        """An automatic block has no hyper-parameters of its own: its constructor sets the tuner dictionary."""
        self.algo_params: dict[str, Any] = {}

    def set_params(self, new_params: Any) -> bool:
        """Replace ``tuner_blocks_dict`` (and its copy upon instantiation) with ``new_params``; return True.

        Raises:
            ArloValueError / ArloTypeError: ``new_params`` is not a non-empty dict of Tuners.
        """
        self.tuner_blocks_dict = _check_tuner_dict(self, new_params, allow_none=False)
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)
        return True

    def stage_settings(self) -> dict[str, Any]:
        """The block's settings and its ``tuner_blocks_dict``."""
        return {**super().stage_settings(), "block_tuner_blocks_dict": self.tuner_blocks_dict}  # type: ignore[misc]

    # -- in a plan: the tuners' nodes and a selection node --------------------------------------------------
    def plan_nodes(self, ctx: Any) -> list[NodeSpec]:
        """One :func:`~arlo_dag.tuners.auto_nodes.tuner_stage` node per tuner (``'<i>:<name>/tuner_<tuner>'``,
        in dictionary order; without a ``tuner_blocks_dict``, the default tuners for ``ctx``) and the
        :func:`~arlo_dag.tuners.auto_nodes.selection_stage` node (``'<i>:<name>'``), which reads them all."""
        tuners = self.tuner_blocks_dict
        if tuners is None:
            tuners = self._default_tuners(ctx.pipeline_type, ctx.has_env)
        owner = f"{type(self).__name__} '{self.obj_name}'"
        specs = [NodeSpec(f"tuner_{name}", tuner_stage, {
            "tuner": tuner, "tuner_name": name, "pipeline_type": ctx.pipeline_type, "block_obj_name": self.obj_name,
            "block_verbosity": self.verbosity}, seed=self.seeder, owner=type(self),
            label=f"{type(tuner).__name__}({self.obj_name}/{name})") for name, tuner in tuners.items()]
        specs.append(NodeSpec("", selection_stage, {
            "metric": self.eval_metric, "kind": self._kind, "pipeline_type": ctx.pipeline_type, "owner": owner,
            "block_obj_name": self.obj_name, "block_verbosity": self.verbosity}, seed=self.seeder, owner=type(self),
            inputs=tuple(f"tuner_{name}" for name in tuners)))
        return specs

    def take_output(self, output: BlockOutput) -> None:
        """After a run of a plan holding this block: keep which tuner was best, its agent and its score."""
        extras = output.extras
        if "best_tuner_name" in extras:
            self.best_tuner_name = extras["best_tuner_name"]
            self.best_tuned_block = extras["best_tuned_block"]
            self.best_tuned_eval = extras["best_tuned_eval"]
            self.block_eval = self.best_tuned_eval

    # -- standalone ---------------------------------------------------------------------------------------------
    def learn(self, train_data: Any = None, env: Any = None, *, store: Any = None,
              executor: Any = None, progress: bool = False) -> BlockOutput:
        """Tune every fitting tuner, relearn the best block on ``train_data`` / ``env`` and return its output.

        Args:
            train_data, env: the original input.
            store (Store, str, None, False), executor (None: each tuner's ``n_jobs``): where the trials cache and
                run.
            progress (bool, False): not used (the tuners' own bars show the trials).

        Raises:
            ArloValueError: ``train_data`` and ``env`` both None.

        Returns:
            BlockOutput: the best block's output (with ``policy_eval`` for a model generation), or an
            empty BlockOutput when no tuner succeeded (``is_learn_successful`` stays False).
        """
        self.pre_learn_check(train_data=train_data, env=env)
        self.is_learn_successful = False
        pipeline_type = "offline" if train_data is not None else "online"
        tuners = self.tuner_blocks_dict
        if tuners is None:
            tuners = self._default_tuners(pipeline_type, env is not None)
        if not tuners:
            self.logger.error(f"'{self.obj_name}': no tuner fits the problem.")
            return BlockOutput(obj_name=self.obj_name)
        outcomes = [run_tuner(name, tuner, train_data, env,
                              lambda t: check_tuned_block(t.block_to_opt, train_data, env, pipeline_type),
                              store=store, executor=executor) for name, tuner in tuners.items()]
        owner = f"'{self.obj_name}'"
        best = self._best_outcome(owner, outcomes)
        if best is None:
            return BlockOutput(obj_name=self.obj_name)
        self.best_tuner_name, self.best_tuned_block, self.best_tuned_eval = best.name, best.agent, best.agent_eval
        return self._relearn_best(owner, self._kind, best, train_data, env, store)

    def _default_tuners(self, pipeline_type: str, has_env: bool) -> dict[str, Tuner]:
        """The tuners used without a ``tuner_blocks_dict`` (none here; AutoModelGeneration: the defaults)."""
        return {}


class AutoModelGeneration(_AutoBlockMixin, ModelGeneration):  # type: ignore[misc]  # learn() takes no 'recompute'
    """Pick the best of several tuned model generation blocks.

    Args:
        eval_metric (Metric): ranks the tuners' best agents.
        obj_name (str): the block's name.
        seeder (int, 2): the block's seed.
        tuner_blocks_dict (dict, None): ``{name: Tuner}`` over ModelGeneration blocks; None: the default
            dictionary of the ARLO reference (:func:`automatic_model_generation_default`) for the problem.
        **unit_args: the other unit arguments (``log_mode``, ``checkpoint_log_path``, ``verbosity``,
            ``n_jobs``, ``job_type``) by keyword.

    Raises:
        ArloTypeError: a ``tuner_blocks_dict`` that is not a dict of Tuners.
    """

    def __init__(self, eval_metric: Metric, obj_name: str, seeder: int = 2,
                 tuner_blocks_dict: dict[str, Tuner] | None = None, **unit_args: Any) -> None:
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, **unit_args)
        self.tuner_blocks_dict = _check_tuner_dict(self, tuner_blocks_dict, allow_none=True)
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)
        self.fully_instantiated = False
        self.info_MDP = None

    _kind = MODEL_GENERATION

    def full_block_instantiation(self, info_MDP: Any) -> bool:
        """Set ``info_MDP``; always True (as in the ARLO reference)."""
        self.info_MDP = info_MDP
        self.fully_instantiated = True
        return True

    def _default_tuners(self, pipeline_type: str, has_env: bool) -> dict[str, Tuner]:
        return default_tuners(pipeline_type == "online", has_env, seeder=self.seeder, logger=self.logger)


class AutoFeatureEngineering(_AutoBlockMixin, FeatureEngineering):  # type: ignore[misc]  # learn() takes no 'recompute'
    """Pick the best of several tuned feature engineering blocks.

    Each tuner's ``block_to_opt`` is a FeatureEngineering block, or an RLPipeline whose first block
    is one (the downstream blocks, untuned, make it evaluable: e.g. FE -> FQI with only the FE's
    hyper-parameters ``to_mutate``).  The best FE block is relearnt on the original input and its
    output returned; ``block_eval`` is its tuning score.

    Args:
        eval_metric (Metric): ranks the tuners' best agents.
        obj_name (str): the block's name.
        seeder (int, 2): the block's seed.
        tuner_blocks_dict (dict): ``{name: Tuner}``, required (the None default raises).
        **unit_args: the other unit arguments (``log_mode``, ``checkpoint_log_path``, ``verbosity``,
            ``n_jobs``, ``job_type``) by keyword.

    Raises:
        ArloValueError / ArloTypeError: a missing or malformed ``tuner_blocks_dict``, a tuner whose
            block is not (and does not start with) a FeatureEngineering block.
    """

    def __init__(self, eval_metric: Metric, obj_name: str, seeder: int = 2,
                 tuner_blocks_dict: dict[str, Tuner] | None = None, **unit_args: Any) -> None:
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, **unit_args)
        self.tuner_blocks_dict = _check_tuner_dict(self, tuner_blocks_dict, allow_none=False)
        for name, tuner in self.tuner_blocks_dict.items():
            if feature_block_of(tuner.block_to_opt) is None:
                raise ArloValueError(f"AutoFeatureEngineering '{obj_name}': tuner {name!r} tunes "
                                     f"{type(tuner.block_to_opt).__name__}; expected a FeatureEngineering block or "
                                     "a pipeline starting with one.")
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)

    _kind = FEATURE_ENGINEERING


class AutoRLPipeline(_TunersOwnerMixin, Block):
    """Jointly tune several pipelines and pick the best.

    Args:
        eval_metric (Metric): ranks the pipelines' best configurations.
        obj_name (str): the block's name.
        online_task (bool, False): the problem is online (True) or offline.
        seeder (int, 2): the block's seed.
        tuner_blocks_dict (dict): ``{name: Tuner}`` whose ``block_to_opt`` are RLPipelines with
            ``is_parametrised`` True; pipelines of the other type (online/offline) are skipped.  Required (the
            None default raises).
        **unit_args: the other unit arguments (``log_mode``, ``checkpoint_log_path``, ``verbosity``,
            ``n_jobs``, ``job_type``) by keyword.

    Raises:
        ArloTypeError: ``online_task`` not a bool, a ``tuner_blocks_dict`` that is not a dict of Tuners.
        ArloValueError: no ``tuner_blocks_dict``, a tuned block that is not a pipeline or has
            ``is_parametrised`` False.
        PipelineConsistencyError: pipelines ending with different kinds of block, or tuners with
            different metrics (class and settings).
    """

    is_parametrised = False
    capabilities = _ALL

    def __init__(self, eval_metric: Metric, obj_name: str, online_task: bool = False, seeder: int = 2,
                 tuner_blocks_dict: dict[str, Tuner] | None = None, **unit_args: Any) -> None:
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, **unit_args)
        if not isinstance(online_task, bool):
            raise ArloTypeError(f"AutoRLPipeline '{obj_name}': 'online_task' must be a bool, got {online_task!r}.")
        self.online_task = online_task
        self.tuner_blocks_dict = _check_tuner_dict(self, tuner_blocks_dict, allow_none=False)
        self._check_structure()
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)

    def default_pipeline_type(self) -> str:
        """'online' or 'offline', after ``online_task``."""
        return "online" if self.online_task else "offline"

    works_on_online_rl = property(lambda self: self.online_task)
    works_on_offline_rl = property(lambda self: not self.online_task)

    def _check_structure(self) -> None:
        """Every tuner tunes a parametrised RLPipeline; the pipelines end with the same kind of block and
        use the same metric.

        Raises:
            ArloValueError / PipelineConsistencyError: naming the tuner.
        """
        last_kinds: dict[str, str | None] = {}
        metric_ids: dict[str, tuple[str, str]] = {}
        for name, tuner in self.tuner_blocks_dict.items():
            block = tuner.block_to_opt
            if not isinstance(block, RLPipeline):
                raise ArloValueError(f"AutoRLPipeline '{self.obj_name}': tuner {name!r} tunes "
                                     f"{type(block).__name__} '{block.obj_name}'; expected an RLPipeline.")
            if not block.is_parametrised:
                raise ArloValueError(f"AutoRLPipeline '{self.obj_name}': tuner {name!r} would mutate "
                                     f"'{block.obj_name}', whose 'is_parametrised' is False.")
            blocks = block.list_of_block_objects
            last_kind = kind_of(blocks[-1]) if blocks else None
            last_kinds[name] = last_kind.__name__ if last_kind is not None else None
            m = tuner.eval_metric
            metric_ids[name] = (type(m).__name__, repr(sorted(m.config().items())))
        if len(set(last_kinds.values())) > 1:
            raise PipelineConsistencyError(f"AutoRLPipeline '{self.obj_name}': the pipelines end with different kinds "
                                           f"of block {last_kinds}; they cannot be compared.")
        if len(set(metric_ids.values())) > 1:
            raise PipelineConsistencyError(f"AutoRLPipeline '{self.obj_name}': the tuners use different metrics "
                                           f"{ {k: v[0] for k, v in metric_ids.items()} }; they cannot be compared.")

    def consistency_check(self, train_data: Any = None, env: Any = None) -> bool:
        """Structure (see the class), then every pipeline of this task type checks its own rules.

        Raises:
            PipelineConsistencyError / ArloValueError: naming the rule and the pipeline.
        """
        self._check_structure()
        for tuner in self.tuner_blocks_dict.values():
            block = tuner.block_to_opt
            if block.pipeline_kind == self.pipeline_type:
                block.consistency_check(train_data=train_data, env=env)
        return True

    def get_params(self) -> dict[str, Tuner]:  # type: ignore[override]  # its parameters are its tuners
        """A deep copy of ``tuner_blocks_dict``."""
        return copy.deepcopy(self.tuner_blocks_dict)

    def set_params(self, new_params: Any) -> bool:
        """Replace ``tuner_blocks_dict`` (checked as at construction); return True.

        Raises:
            ArloValueError / ArloTypeError / PipelineConsistencyError: as at construction.
        """
        self.tuner_blocks_dict = _check_tuner_dict(self, new_params, allow_none=False)
        self._check_structure()
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)
        return True

    def learn(self, train_data: Any = None, env: Any = None, *, store: Any = None,  # type: ignore[override]
              executor: Any = None, progress: bool = False) -> BlockOutput:
        """Tune each pipeline of this task type, relearn the best on the original input, return its output.

        Args:
            train_data, env: the original input.
            store (Store, str, None, False), executor (None: each tuner's ``n_jobs``): where the trials cache and
                run.
            progress (bool, False): not used.

        Returns:
            BlockOutput: the best pipeline's output (``policy_eval`` included), or an empty one when
            no tuner succeeded.

        Raises:
            PipelineConsistencyError / ArloValueError: before any trial (see :meth:`consistency_check`).
        """
        self.pre_learn_check(train_data=train_data, env=env)
        self.consistency_check(train_data=train_data, env=env)
        self.is_learn_successful = False

        def check(tuner):
            if tuner.block_to_opt.pipeline_kind != self.pipeline_type:
                raise ArloValueError(f"pipeline '{tuner.block_to_opt.obj_name}' is {tuner.block_to_opt.pipeline_kind}"
                                     f", the task is {self.pipeline_type}")

        outcomes = [run_tuner(name, tuner, train_data, env, check, store=store, executor=executor)
                    for name, tuner in self.tuner_blocks_dict.items()]
        owner = f"AutoRLPipeline '{self.obj_name}'"
        best = self._best_outcome(owner, outcomes)
        if best is None:
            return BlockOutput(obj_name=self.obj_name)
        self.best_tuner_name, self.best_pipeline, self.best_pipeline_eval = best.name, best.agent, best.agent_eval
        # the best pipeline relearnt with this block's metric, as a model generation block is
        return self._relearn_best(owner, MODEL_GENERATION, best, train_data, env, store)
