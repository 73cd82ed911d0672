"""Automatic blocks (§9, §16, §17): :class:`AutoModelGeneration`, :class:`AutoFeatureEngineering`,
:class:`AutoRLPipeline`.

Each holds a ``tuner_blocks_dict`` (``{name: Tuner}``), runs every tuner that fits the problem
(skipping, with a log line, those whose block does not fit or whose metric and input loader do
not agree), keeps the best result according to its own ``eval_metric`` and relearns the best block
on the original input.  ``is_parametrised`` is False: they are not tuned themselves, so they can
sit inside a pipeline that another tuner tunes.

Inside a pipeline, :class:`AutoModelGeneration` and :class:`AutoFeatureEngineering` run as one
stage (their tuners run serially inside it, without the store, whatever their ``n_jobs``); the stage
is cached like any other, under a key of the tuners that determine its result.  Standalone, their
``learn()`` sends the trials to the executor given (none: each tuner's ``n_jobs``) and caches through
the store given.
"""

import copy
import importlib

from arlo_dag.blocks import metrics
from arlo_dag.blocks.kinds import FeatureEngineering, ModelGeneration, kind_of
from arlo_dag.blocks.pipeline import RLPipeline
from arlo_dag.core.errors import ArloError, ArloTypeError, ArloValueError, PipelineConsistencyError, StageError
from arlo_dag.engine.block import Block
from arlo_dag.engine.executor import SerialExecutor
from arlo_dag.engine.output import BlockOutput, Capabilities, stage
from arlo_dag.tuners.base import Tuner
from arlo_dag.tuners.genetic import TunerGenetic
from arlo_dag.units.hyperparameter import Integer, Real
from arlo_dag.units.input_loaders import (
    LoadSameEnv,
    LoadUniformSubSampleWithReplacement,
    LoadUniformSubSampleWithReplacementAndEnv,
)

__all__ = ["AutoModelGeneration", "AutoFeatureEngineering", "AutoRLPipeline", "automatic_model_generation_default",
           "auto_block_stage"]

_ALL = Capabilities(online=True, offline=True, box_actions=True, discrete_actions=True, box_observations=True,
                    discrete_observations=True)
_NOT_TUNED = ("verbosity", "random_state", "n_jobs", "seed", "n_train_samples")


def _check_tuner_dict(owner, tuner_blocks_dict, allow_none):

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


def _tunable_default(block):
    """Mark the ranged numeric hyper-parameters of a default block ``to_mutate`` (model ids, seeds excluded)."""
    params = block.get_params()
    for name, hp in params.items():
        if isinstance(hp, (Real, Integer)) and hp.range_of_values is not None and name not in _NOT_TUNED:
            hp.to_mutate = True
    block.set_params(params)
    return block


def automatic_model_generation_default(train_data=None, env=None, online=None, seeder=2, logger=None,
                                       n_agents=10, n_generations=10):
    """The default tuner dictionary of §16, built for the problem at hand.

    - offline with an env: ``ModelGenerationMushroomOfflineFQI`` / ``DiscountedReward`` (10 episodes) /
      ``TunerGenetic`` / ``LoadUniformSubSampleWithReplacementAndEnv`` (10000 samples);
    - offline without env: FQI / ``TDError`` / ``TunerGenetic`` / ``LoadUniformSubSampleWithReplacement``;
    - online: ``ModelGenerationMushroomOnlinePPO`` / ``DiscountedReward`` (10 episodes) / ``TunerGenetic`` /
      ``LoadSameEnv``.

    Entries whose block or metric class does not exist (yet) in ``stages`` / ``arlo_dag.blocks.metrics``, or
    that do not fit the problem, are skipped with a log line.  The genetic tuners use ``n_agents`` and
    ``n_generations`` (ARLO's class defaults, 10 and 100, are hours of work).

    Returns:
        dict: ``{name: TunerGenetic}`` (possibly empty).
    """


    def log(msg):
        if logger is not None:
            logger.info(msg)

    try:
        library = importlib.import_module("stages")
    except ImportError:
        log("the 'stages' block library is not importable: no default tuner.")
        return {}
    if online is None:
        online = train_data is None
    wanted = []
    if not online and env is not None:
        wanted.append(("offline_fqi_env", "ModelGenerationMushroomOfflineFQI", "DiscountedReward",
                       LoadUniformSubSampleWithReplacementAndEnv))
    if not online and env is None:
        wanted.append(("offline_fqi_td", "ModelGenerationMushroomOfflineFQI", "TDError",
                       LoadUniformSubSampleWithReplacement))
    if online:
        wanted.append(("online_ppo", "ModelGenerationMushroomOnlinePPO", "DiscountedReward", LoadSameEnv))
    out = {}
    for name, block_name, metric_name, loader_cls in wanted:
        block_cls = getattr(library, block_name, None)
        metric_cls = getattr(metrics, metric_name, None)
        if block_cls is None or metric_cls is None:
            log(f"default tuner '{name}' skipped: {block_name if block_cls is None else metric_name} does not exist.")
            continue
        try:
            metric = (metric_cls(obj_name=f"{name}_metric", n_episodes=10, batch=True, seeder=seeder)
                      if metric_name == "DiscountedReward" else metric_cls(obj_name=f"{name}_metric", seeder=seeder))
            block = _tunable_default(block_cls(eval_metric=metric, obj_name=f"{name}_block", seeder=seeder))
            loader = (loader_cls(obj_name=f"{name}_loader", seeder=seeder) if loader_cls is LoadSameEnv
                      else loader_cls(obj_name=f"{name}_loader", single_split_length=10000, seeder=seeder))
            out[name] = TunerGenetic(block_to_opt=block, eval_metric=metric, input_loader=loader, obj_name=name,
                                     seeder=seeder, n_agents=n_agents, n_generations=n_generations, verbosity=1)
        except ArloError as exc:
            log(f"default tuner '{name}' skipped: {exc}")
    return out


def _run_tuners(owner, tuners, train_data, env, store, executor, prepare):
    """Tune every fitting tuner; return ``(best_agent, best_eval, best_name)`` (Nones when none succeeded).

    ``prepare(tuner)`` checks the tuner's block on the problem and raises ArloError to skip it.
    """
    best, best_eval, best_name = None, None, None
    for name, tuner in tuners.items():
        if not tuner.is_metric_consistent_with_input_loader():
            owner.logger.info(f"tuner '{name}' skipped: its metric and input loader are not consistent.")
            continue
        try:
            prepare(tuner)
        except ArloError as exc:  # the tuner's block does not fit this problem: skip it, as ARLO does
            owner.logger.info(f"tuner '{name}' skipped: {exc}")
            continue
        try:
            agent, agent_eval = tuner.tune(train_data=train_data, env=env, executor=executor, store=store)
        except ArloError as exc:  # a real failure while tuning: say so loudly, then go on with the others
            owner.logger.error(f"tuner '{name}' failed while tuning: {type(exc).__name__}: {exc}")
            continue
        if agent is None:
            owner.logger.info(f"tuner '{name}' found no working configuration.")
            continue
        if best is None or owner.eval_metric.improves_on(agent_eval, best_eval):
            best, best_eval, best_name = agent, agent_eval, name
    return best, best_eval, best_name


def _check_tuned_block(block, train_data, env, pipeline_type):
    """Check a tuner's block on the problem as a step of a ``pipeline_type`` run (a pipeline checks its own rules)."""
    if isinstance(block, RLPipeline):
        block.pre_learn_check(train_data=train_data, env=env)
    else:
        block.in_pipeline(pipeline_type).pre_learn_check(train_data=train_data, env=env)


class _TunersOwnerMixin:
    """The parts every automatic block (AutoModelGeneration, AutoFeatureEngineering, AutoRLPipeline) shares."""

    def update_verbosity(self, new_verbosity):
        super().update_verbosity(new_verbosity)
        for tuner in (getattr(self, "tuner_blocks_dict", None) or {}).values():
            tuner.update_verbosity(new_verbosity)

    def analyse(self):
        raise NotImplementedError("analyse() is not implemented in the reference either.")


class _AutoBlockMixin(_TunersOwnerMixin):
    """The parts AutoModelGeneration and AutoFeatureEngineering share."""

    is_parametrised = False
    capabilities = _ALL

    def get_params(self):
        """A deep copy of ``tuner_blocks_dict`` (§17)."""
        return copy.deepcopy(getattr(self, "tuner_blocks_dict", None) or {})

    def set_params(self, new_params):
        """Replace ``tuner_blocks_dict`` (and its copy upon instantiation) with ``new_params``."""
        if not getattr(self, "_ready", False):  # the kind's __init__ sets its (empty) default params
            self.algo_params = {}
            return True
        self.tuner_blocks_dict = _check_tuner_dict(self, new_params, allow_none=False)
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)
        return True

    def pre_learn_check(self, train_data=None, env=None):
        """Always True (§17): blocks that do not fit the problem are skipped in :meth:`learn`."""
        if train_data is None and env is None:
            raise ArloValueError(f"Block '{self.obj_name}': 'train_data' and 'env' cannot both be None.")
        if getattr(self, "tuner_blocks_dict_upon_instantiation", None) is not None:
            self.tuner_blocks_dict = copy.deepcopy(self.tuner_blocks_dict_upon_instantiation)
        return True

    def stage_settings(self):
        return {**super().stage_settings(), "block_tuner_blocks_dict": self.tuner_blocks_dict,
                "block_auto_class": type(self), "block_auto_metric": self.eval_metric}

    def learn(self, train_data=None, env=None, *, store=None, executor=None, progress=False):
        """Tune every fitting tuner, relearn the best block on ``train_data`` / ``env`` and return its output.

        Args:
            train_data, env: the original input; store, executor: where the trials cache and run.

        Returns:
            BlockOutput: the best block's output (with ``policy_eval`` for a model generation), or an
            empty BlockOutput when no tuner succeeded (``is_learn_successful`` stays False).
        """
        self.pre_learn_check(train_data=train_data, env=env)
        pipeline_type = "offline" if train_data is not None else "online"
        return self._auto_learn(train_data, env, store, executor, pipeline_type)

    def _auto_learn(self, train_data, env, store, executor, pipeline_type):
        self.is_learn_successful = False
        tuners = self.tuner_blocks_dict
        if tuners is None:
            tuners = self._default_tuners(train_data, env, pipeline_type)
        if not tuners:
            self.logger.error(f"'{self.obj_name}': no tuner fits the problem.")
            return BlockOutput(obj_name=self.obj_name)
        best, best_eval, name = _run_tuners(self, tuners, train_data, env, store, executor,
                                            lambda t: _check_tuned_block(t.block_to_opt, train_data, env,
                                                                         pipeline_type))
        if best is None:
            self.logger.error(f"'{self.obj_name}': no tuner was tuned successfully.")
            return BlockOutput(obj_name=self.obj_name)
        self.best_tuner_name, self.best_tuned_block, self.best_tuned_eval = name, best, best_eval
        out = self._relearn(best, train_data, env, store)
        self.block_eval = best_eval if out.policy_eval is None else out.policy_eval["eval_mean"]
        self.is_learn_successful = True
        self.logger.info(f"'{self.obj_name}': best is tuner '{name}' ({best_eval:.6g} while tuning).")
        return out

    def _default_tuners(self, train_data, env, pipeline_type):
        return {}


class AutoModelGeneration(_AutoBlockMixin, ModelGeneration):
    """Pick the best of several tuned model generation blocks (§17.1).

    Args:
        eval_metric (Metric): ranks the tuners' best agents.
        obj_name (str); seeder (int, 2);
        tuner_blocks_dict (dict, None): ``{name: Tuner}`` over ModelGeneration blocks; None: the
            default dictionary of §16 (:func:`automatic_model_generation_default`) for the problem.
        (and the AbstractUnit arguments)

    Raises:
        ArloTypeError: a ``tuner_blocks_dict`` that is not a dict of Tuners.
    """

    def __init__(self, eval_metric, obj_name, seeder=2, tuner_blocks_dict=None, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.tuner_blocks_dict = _check_tuner_dict(self, tuner_blocks_dict, allow_none=True)
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)
        self.fully_instantiated = False
        self.info_MDP = None
        self._ready = True

    def full_block_instantiation(self, info_MDP):
        """Set ``info_MDP``; always True (§17)."""
        self.info_MDP = info_MDP
        self.fully_instantiated = True
        return True

    def _default_tuners(self, train_data, env, pipeline_type):
        return automatic_model_generation_default(train_data=train_data, env=env,
                                                  online=pipeline_type == "online", seeder=self.seeder,
                                                  logger=self.logger)

    def _relearn(self, best, train_data, env, store):
        agent = copy.deepcopy(best)
        agent.eval_metric = copy.deepcopy(self.eval_metric)
        return agent.learn(train_data=train_data, env=env, store=store, progress=False)


class AutoFeatureEngineering(_AutoBlockMixin, FeatureEngineering):
    """Pick the best of several tuned feature engineering blocks.

    Each tuner's ``block_to_opt`` is a FeatureEngineering block, or an RLPipeline whose first block
    is one (the downstream blocks, untuned, make it evaluable: e.g. FE -> FQI with only the FE's
    hyper-parameters ``to_mutate``).  The best FE block is relearnt on the original input and its
    output returned; ``block_eval`` is its tuning score.

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2), tuner_blocks_dict (dict): required.

    Raises:
        ArloValueError / ArloTypeError: a missing or malformed ``tuner_blocks_dict``, a tuner whose
            block is not (and does not start with) a FeatureEngineering block.
    """

    def __init__(self, eval_metric, obj_name, seeder=2, tuner_blocks_dict=None, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.tuner_blocks_dict = _check_tuner_dict(self, tuner_blocks_dict, allow_none=False)
        for name, tuner in self.tuner_blocks_dict.items():
            if self._fe_of(tuner.block_to_opt) is None:
                raise ArloValueError(f"AutoFeatureEngineering '{obj_name}': tuner {name!r} tunes "
                                     f"{type(tuner.block_to_opt).__name__}; expected a FeatureEngineering block or "
                                     "a pipeline starting with one.")
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)
        self._ready = True

    @staticmethod
    def _fe_of(block):
        if isinstance(block, FeatureEngineering):
            return block
        blocks = getattr(block, "list_of_block_objects", None)
        if blocks and isinstance(blocks[0], FeatureEngineering):
            return blocks[0]
        return None

    def _relearn(self, best, train_data, env, store):
        fe = copy.deepcopy(self._fe_of(best))
        return fe.learn(train_data=train_data, env=env, store=store, progress=False)


@stage(version="1")
def auto_block_stage(params, data, env, seed):
    """An automatic block inside a pipeline: rebuild it and run its tuners serially, without the store."""
    cls = params["block_auto_class"]
    block = cls(eval_metric=params["block_auto_metric"], obj_name=params["block_obj_name"], seeder=seed,
                tuner_blocks_dict=copy.deepcopy(params["block_tuner_blocks_dict"]), verbosity=1)
    # serial, given explicitly: a tuner's n_jobs must not start a LocalCluster inside a stage (which may
    # itself run on a Dask worker)
    out = block._auto_learn(data, env, store=False, executor=SerialExecutor(progress=False),
                            pipeline_type="offline" if data is not None else "online")
    if not block.is_learn_successful:

        raise StageError(f"{cls.__name__} '{params['block_obj_name']}': no tuner was tuned successfully.")
    return out.replace(obj_name=params["block_obj_name"])


AutoModelGeneration.stage_function = staticmethod(auto_block_stage)
AutoFeatureEngineering.stage_function = staticmethod(auto_block_stage)


class AutoRLPipeline(_TunersOwnerMixin, Block):
    """Jointly tune several pipelines and pick the best (§9.1).

    Args:
        eval_metric (Metric): ranks the pipelines' best configurations.
        obj_name (str); online_task (bool, False): the problem is online (True) or offline;
        tuner_blocks_dict (dict): ``{name: Tuner}`` whose ``block_to_opt`` are RLPipelines with
            ``is_parametrised`` True; pipelines of the other type (online/offline) are skipped.
        (and the AbstractUnit arguments)

    Raises:
        ArloValueError: no ``tuner_blocks_dict``, a tuned block that is not a pipeline or has
            ``is_parametrised`` False.
        PipelineConsistencyError: pipelines ending with different kinds of block, or tuners with
            different metrics (class and settings).
    """

    is_parametrised = False
    capabilities = _ALL

    def __init__(self, eval_metric, obj_name, online_task=False, seeder=2, tuner_blocks_dict=None, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        if not isinstance(online_task, bool):
            raise ArloTypeError(f"AutoRLPipeline '{obj_name}': 'online_task' must be a bool, got {online_task!r}.")
        self.online_task = online_task
        self.tuner_blocks_dict = _check_tuner_dict(self, tuner_blocks_dict, allow_none=False)
        self._check_structure()
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)

    def default_pipeline_type(self):
        return "online" if self.online_task else "offline"

    works_on_online_rl = property(lambda self: self.online_task)
    works_on_offline_rl = property(lambda self: not self.online_task)

    def _check_structure(self):

        last_kinds, metric_ids = {}, {}
        for name, tuner in self.tuner_blocks_dict.items():
            block = tuner.block_to_opt
            if not isinstance(block, RLPipeline):
                raise ArloValueError(f"AutoRLPipeline '{self.obj_name}': tuner {name!r} tunes "
                                     f"{type(block).__name__} '{block.obj_name}'; expected an RLPipeline.")
            if not block.is_parametrised:
                raise ArloValueError(f"AutoRLPipeline '{self.obj_name}': tuner {name!r} would mutate "
                                     f"'{block.obj_name}', whose 'is_parametrised' is False.")
            blocks = block.list_of_block_objects
            last_kinds[name] = kind_of(blocks[-1]).__name__ if blocks and kind_of(blocks[-1]) else None
            m = tuner.eval_metric
            metric_ids[name] = (type(m).__name__, repr(sorted(m.config().items())))
        if len(set(last_kinds.values())) > 1:
            raise PipelineConsistencyError(f"AutoRLPipeline '{self.obj_name}': the pipelines end with different kinds "
                                           f"of block {last_kinds}; they cannot be compared.")
        if len(set(metric_ids.values())) > 1:
            raise PipelineConsistencyError(f"AutoRLPipeline '{self.obj_name}': the tuners use different metrics "
                                           f"{ {k: v[0] for k, v in metric_ids.items()} }; they cannot be compared.")

    def consistency_check(self, train_data=None, env=None):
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

    def pre_learn_check(self, train_data=None, env=None):
        """Always True (§9): pipelines of the other task type are skipped in :meth:`learn`."""
        if train_data is None and env is None:
            raise ArloValueError(f"AutoRLPipeline '{self.obj_name}': 'train_data' and 'env' cannot both be None.")
        self.tuner_blocks_dict = copy.deepcopy(self.tuner_blocks_dict_upon_instantiation)
        return True

    def get_params(self):
        """A deep copy of ``tuner_blocks_dict``."""
        return copy.deepcopy(self.tuner_blocks_dict)

    def set_params(self, new_params):
        """Replace ``tuner_blocks_dict`` (checked as at construction)."""
        self.tuner_blocks_dict = _check_tuner_dict(self, new_params, allow_none=False)
        self._check_structure()
        self.tuner_blocks_dict_upon_instantiation = copy.deepcopy(self.tuner_blocks_dict)
        return True

    def learn(self, train_data=None, env=None, *, store=None, executor=None, progress=False):
        """Tune each pipeline of this task type, relearn the best on the original input, return its output.

        Returns:
            BlockOutput: the best pipeline's output (``policy_eval`` included), or an empty one when
            no tuner succeeded.

        Raises:
            PipelineConsistencyError / ArloValueError: before any trial (see :meth:`consistency_check`).
        """
        self.pre_learn_check(train_data=train_data, env=env)
        self.consistency_check(train_data=train_data, env=env)
        self.is_learn_successful = False

        def prepare(tuner):
            if tuner.block_to_opt.pipeline_kind != self.pipeline_type:
                raise ArloValueError(f"pipeline '{tuner.block_to_opt.obj_name}' is {tuner.block_to_opt.pipeline_kind}"
                                     f", the task is {self.pipeline_type}")

        best, best_eval, name = _run_tuners(self, self.tuner_blocks_dict, train_data, env, store, executor, prepare)
        if best is None:
            self.logger.error(f"AutoRLPipeline '{self.obj_name}': no tuner was tuned successfully.")
            return BlockOutput(obj_name=self.obj_name)
        self.best_tuner_name, self.best_pipeline, self.best_pipeline_eval = name, best, best_eval
        agent = copy.deepcopy(best)
        agent.eval_metric = copy.deepcopy(self.eval_metric)
        out = agent.learn(train_data=train_data, env=env, store=store, progress=False)
        self.block_eval = best_eval if out.policy_eval is None else out.policy_eval["eval_mean"]
        self.is_learn_successful = True
        self.logger.info(f"AutoRLPipeline '{self.obj_name}': best is tuner '{name}' ({best_eval:.6g} while tuning).")
        return out
