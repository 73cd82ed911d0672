"""The :class:`Block` base: parameters, checks and ``learn()`` on the engine."""

import copy
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import ArloTypeError, ArloValueError, CapabilityError
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.engine.dag import NodeSpec
from arlo_dag.engine.metric import Metric
from arlo_dag.engine.output import PIPELINE_TYPES, UNHASHED_SETTINGS, Capabilities
from arlo_dag.engine.run import infer_pipeline_type, run_blocks
from arlo_dag.units.dataset import BaseDataSet
from arlo_dag.units.environment import EnvSpec, as_env_spec, env_info
from arlo_dag.units.hyperparameter import HyperParameter

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.dag import PlanContext
    from arlo_dag.engine.output import BlockOutput

__all__ = ["Block"]


class Block(AbstractUnit):
    """Base of every block.

    Subclasses declare ``capabilities`` (a :class:`Capabilities`), ``is_parametrised`` and
    ``stage_function`` (a pure stage, see the module docstring, its version given with
    ``@stage(version=...)``), and may override :meth:`stage_settings` to pass further plain values
    to their stage.  ``generates_data`` (default False) declares that the block's output dataset is
    made from the environment alone (data generation blocks): the engine checks the next block
    against the spaces of that dataset-to-be.

    Args:
        eval_metric (Metric): the metric that ranks this block.
        obj_name (str): name of the block (unique inside a pipeline).
        seeder (int, 2), log_mode (str, 'console'), checkpoint_log_path (str, None), verbosity (int, 3),
            n_jobs (int, 1), job_type (str, 'process'): the :class:`AbstractUnit` arguments.

    Raises:
        ArloTypeError: when ``eval_metric`` is not a :class:`Metric`.
    """

    capabilities = Capabilities()
    is_parametrised = True
    generates_data = False
    stage_function: Any = None
    _pipeline_type: str | None = None  # set by in_pipeline() on the copy it returns, or by assigning pipeline_type

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "stage_version" in cls.__dict__:
            raise ArloTypeError(f"Block class {cls.__qualname__} declares 'stage_version': the one version knob is "
                                "@stage(version=...) on its stage function (code changes are seen by the hasher).")
        fn = cls.__dict__.get("stage_function")
        if fn is not None and not isinstance(fn, staticmethod):
            raise ArloTypeError(f"Block class {cls.__qualname__}: 'stage_function' must be wrapped in staticmethod(), "
                                f"e.g. stage_function = staticmethod({getattr(fn, '__name__', 'my_stage')}).")

    def __init__(self, eval_metric: Metric, obj_name: str, seeder: int = 2, log_mode: str = "console",
                 checkpoint_log_path: str | None = None, verbosity: int = 3, n_jobs: int = 1,
                 job_type: str = "process") -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)

        if not isinstance(eval_metric, Metric):
            raise ArloTypeError(f"Block '{obj_name}': 'eval_metric' must be a Metric, got {type(eval_metric).__name__}.")
        self.eval_metric = eval_metric
        self.is_learn_successful = False
        self.block_eval: Any = None
        self.algo_params: dict[str, HyperParameter] = {}
        self.last_run: Any = None

    # -- reference members derived from the declared capabilities ------------------------------------
    works_on_online_rl = property(lambda self: self.capabilities.online)
    works_on_offline_rl = property(lambda self: self.capabilities.offline)
    works_on_box_action_space = property(lambda self: self.capabilities.box_actions)
    works_on_discrete_action_space = property(lambda self: self.capabilities.discrete_actions)
    works_on_box_observation_space = property(lambda self: self.capabilities.box_observations)
    works_on_discrete_observation_space = property(lambda self: self.capabilities.discrete_observations)

    # -- pipeline type: passed in by the run (a run never writes it on the user's block) ---------------------
    @property
    def pipeline_type(self) -> str:
        """'online' or 'offline': the type this block is checked and planned for.

        The type a run passed in (see :meth:`in_pipeline`) or the user assigned, else
        :meth:`default_pipeline_type`.  Assigning it, as ARLO's scripts do before a standalone
        ``learn()`` (``data_gen.pipeline_type = 'offline'``), binds this block to that type; a pipeline
        still plans its own bound copies of its blocks and leaves them as they are.

        Raises:
            ArloValueError: on assignment, a value other than 'online' or 'offline'.
        """
        return self._pipeline_type or self.default_pipeline_type()

    @pipeline_type.setter
    def pipeline_type(self, value: str) -> None:
        if value not in PIPELINE_TYPES:
            raise ArloValueError(f"Block '{self.obj_name}': 'pipeline_type' must be 'online' or 'offline', got "
                                 f"{value!r}.")
        self._pipeline_type = value

    def default_pipeline_type(self) -> str:
        """The type of a block no run has bound: 'online' when it works online, else 'offline'."""
        return "online" if self.capabilities.online else "offline"

    @property
    def bound_pipeline_type(self) -> str | None:
        """The type passed in with :meth:`in_pipeline` (None when none was)."""
        return self._pipeline_type

    def in_pipeline(self, pipeline_type: str) -> "Block":
        """This block as a step of a ``pipeline_type`` run: a shallow copy bound to that type (``self``
        when already bound to it).  ``self`` is not changed.

        Raises:
            ArloValueError: ``pipeline_type`` is not 'online' or 'offline'.
        """
        if pipeline_type not in PIPELINE_TYPES:
            raise ArloValueError(f"Block '{self.obj_name}': 'pipeline_type' must be 'online' or 'offline', got "
                                 f"{pipeline_type!r}.")
        if self._pipeline_type == pipeline_type:
            return self
        bound = copy.copy(self)
        bound._pipeline_type = pipeline_type
        return bound

    def infer_pipeline_type(self, train_data: BaseDataSet | None = None, env: Any = None) -> str:
        """The type a standalone run on ``train_data`` (default None) and ``env`` (default None, unused) has:
        the bound one; else the one type the block works on; else 'offline' when a dataset is given,
        'online' otherwise."""
        return infer_pipeline_type([self], train_data)

    # -- metric ---------------------------------------------------------------------------------------------
    def get_metric(self) -> Metric:
        """The metric that ranks this block."""
        return self.eval_metric

    def set_metric(self, new_metric: Metric) -> bool:
        """Rank this block with ``new_metric``; returns True.

        Raises:
            ArloTypeError: ``new_metric`` is not a :class:`Metric`.
        """
        if not isinstance(new_metric, Metric):
            raise ArloTypeError(f"Block '{self.obj_name}': 'new_metric' must be a Metric.")
        self.eval_metric = new_metric
        return True

    def update_verbosity(self, new_verbosity: int) -> None:
        """Set the verbosity of the block and of its metric to ``new_verbosity``."""
        super().update_verbosity(new_verbosity)
        self.eval_metric.update_verbosity(new_verbosity)

    # -- parameters -----------------------------------------------------------------------------------------
    def get_params(self) -> dict[str, HyperParameter]:
        """A deep copy of the flat dict of :class:`HyperParameter` objects (``{}`` when there are none)."""
        return copy.deepcopy(self.algo_params)

    def set_params(self, new_params: dict[str, HyperParameter]) -> bool:
        """Replace ``algo_params`` with ``new_params`` (a flat dict of HyperParameter objects); returns True.

        Raises:
            ArloTypeError: when ``new_params`` is not such a dict.
        """
        _check_flat_hp_dict(new_params, self.obj_name)
        self.algo_params = copy.deepcopy(new_params)
        return True

    def stage_settings(self) -> dict[str, Any]:
        """Plain values the stage needs beyond the hyper-parameters (override to add some).

        Their names start with ``block_`` so that they never clash with hyper-parameter names.
        ``block_verbosity`` is left out of the cache key.
        """
        return {"block_n_jobs": self.n_jobs, "block_job_type": self.job_type, "block_verbosity": self.verbosity,
                "block_obj_name": self.obj_name}

    def stage_params(self) -> dict[str, Any]:
        """The plain-valued dict the stage function receives: hyper-parameter values and settings.

        Raises:
            ArloValueError: a hyper-parameter name clashes with a setting's.
        """
        values = {name: hp.current_actual_value for name, hp in self.algo_params.items()}
        clash = set(values) & set(self.stage_settings())
        if clash:
            raise ArloValueError(f"Block '{self.obj_name}': hyper-parameter names {sorted(clash)} clash with "
                                 "block settings.")
        return {**values, **self.stage_settings()}

    def plan_nodes(self, ctx: "PlanContext") -> list[NodeSpec]:
        """The nodes this block contributes to a plan (the node-expansion protocol of
        :mod:`arlo_dag.engine.dag`): by default one node running :attr:`stage_function` on
        :meth:`stage_params`, reading what enters the block.  A composite block overrides this and
        returns several :class:`~arlo_dag.engine.dag.NodeSpec`; the last one is the block's output.

        Args:
            ctx (PlanContext): the run's pipeline type, whether a dataset / an environment reach the
                block, its index in the chain.
        """
        return [NodeSpec(name="", fn=self.stage_function, params=self.stage_params(), seed=self.seeder,
                         owner=type(self))]

    # -- checks ---------------------------------------------------------------------------------------------
    def pre_learn_check(self, train_data: BaseDataSet | None = None, env: Any = None) -> bool:
        """Check that this block fits the problem, before any work; returns True.

        Args:
            train_data (BaseDataSet, None): the dataset the block would learn from.
            env (BaseEnvironment | EnvSpec, None): the environment.

        Raises:
            ArloTypeError: ``train_data`` / ``env`` of the wrong type.
            ArloValueError: both are None.
            CapabilityError: the block does not work on this pipeline type or these spaces.
        """

        if self._pipeline_type is None:  # standalone: the inputs say which type of run this is
            inferred = self.infer_pipeline_type(train_data, env)
            if inferred != self.pipeline_type:
                return self.in_pipeline(inferred).pre_learn_check(train_data=train_data, env=env)
        if train_data is None and env is None:
            raise ArloValueError(f"Block '{self.obj_name}': 'train_data' and 'env' cannot both be None.")
        if train_data is not None and not isinstance(train_data, BaseDataSet):
            raise ArloTypeError(f"Block '{self.obj_name}': 'train_data' must be a BaseDataSet, got "
                                f"{type(train_data).__name__}.")
        if env is not None and not isinstance(env, EnvSpec):
            env = as_env_spec(env, f"{self.obj_name}.env")
        action_space, observation_space = _spaces_of(train_data, env)
        problems = self.capabilities.problems(self.pipeline_type, action_space, observation_space)
        if problems:
            raise CapabilityError(f"Block '{self.obj_name}' ({type(self).__name__}) cannot be used here: "
                                  + "; ".join(problems) + ".")
        self.check_inputs(train_data, env)
        return True

    def check_inputs(self, train_data: BaseDataSet | None, env: EnvSpec | None) -> None:
        """Kind-specific checks of the inputs ``train_data`` and ``env`` (which of them are required); the
        default checks nothing."""

    # -- identity for hashing -------------------------------------------------------------------------------
    def __arlo_hash__(self) -> dict[str, Any]:
        params = {k: v for k, v in self.stage_params().items() if k not in UNHASHED_SETTINGS}
        return {"class": type(self), "stage": self.stage_function, "params": params, "seeder": self.seeder,
                "metric": self.eval_metric, "pipeline_type": self.pipeline_type}

    # -- running --------------------------------------------------------------------------------------------
    def learn(self, train_data: BaseDataSet | None = None, env: Any = None, *, store: "Store | str | bool | None" = None,
              executor: Any = None, progress: bool = False, recompute: Any = ()) -> "BlockOutput":
        """Run this block's stage on the inputs (through the cache) and return its :class:`BlockOutput`.

        Args:
            train_data (TabularDataSet, None), env (BaseEnvironment or EnvSpec, None): the inputs.
            store (Store, str, None, False): the cache; None uses ``$ARLO_DAG_CACHE`` or
                ``.arlo_cache``; False runs without a cache.
            executor (SerialExecutor or DaskExecutor, None): default serial.
            progress (bool, False): show a progress bar.
            recompute (list[str], ()): run this block's stage again although stored (``[obj_name]``).

        The run's per-stage records are kept in ``self.last_run``.
        """

        result = run_blocks([self], train_data=train_data, env=env, eval_metric=self._evaluation_metric(),
                            store=store, executor=executor, progress=progress, owner=self, recompute=recompute)
        output: BlockOutput = result.output
        return output

    def take_output(self, output: "BlockOutput") -> None:
        """Keep on the block what ARLO keeps after learning (its own ``learn()`` or a pipeline's).

        Called with the block's :class:`BlockOutput` after every run that contains it; the default
        keeps nothing (the stage is pure: this is the one place a block's members follow a run).
        FSCMI keeps ``ordered_features`` here.
        """

    def _evaluation_metric(self) -> Metric | None:
        """The metric a standalone :meth:`learn` evaluates the output with (None: no evaluation)."""
        return None


def _spaces_of(train_data: BaseDataSet | None, env: EnvSpec | None) -> tuple[Any, Any]:
    """``(action space, observation space)`` of the dataset, else of the environment (None, None: neither)."""
    if train_data is not None:
        return train_data.action_space, train_data.observation_space
    if env is not None:
        info = env_info(env)
        return info.action_space, info.observation_space
    return None, None


def _check_flat_hp_dict(params: object, owner: str) -> None:
    """Raise ArloTypeError unless ``params`` is a flat dict of HyperParameter objects (``owner``: the block's
    name, for the message)."""
    if not isinstance(params, dict):
        raise ArloTypeError(f"Block '{owner}': parameters must be a dict, got {type(params).__name__}.")
    for name, hp in params.items():
        if isinstance(hp, dict):
            raise ArloTypeError(f"Block '{owner}': parameters must be a flat dict; '{name}' is a dict.")
        if not isinstance(hp, HyperParameter):
            raise ArloTypeError(f"Block '{owner}': parameter '{name}' must be a HyperParameter (Real, Integer, "
                                f"Categorical), got {type(hp).__name__}.")
