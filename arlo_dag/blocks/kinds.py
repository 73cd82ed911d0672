"""The four kinds of pipeline block of the ARLO reference: DataGeneration, DataPreparation, FeatureEngineering,
ModelGeneration.  Each fixes which inputs it needs; concrete blocks live in the ``stages`` package."""

import difflib
from typing import Any

from arlo_dag.core.errors import ArloTypeError, ArloValueError, CapabilityError, DataSetError
from arlo_dag.core.spaces import is_discrete
from arlo_dag.engine.block import Block
from arlo_dag.engine.metric import Metric
from arlo_dag.engine.output import Capabilities
from arlo_dag.units.dataset import BaseDataSet, TabularDataSet
from arlo_dag.units.environment import env_info
from arlo_dag.units.policy import REGRESSOR_TYPES, BasePolicy

__all__ = ["DataGeneration", "DataPreparation", "FeatureEngineering", "ModelGeneration", "BLOCK_KINDS",
           "kind_of"]


class _BlockKind(Block):
    """What the four kinds share: ``algo_params`` checked and merged into the block's defaults, and
    the checks of the hyper-parameters and of the entering dataset that every ``learn()`` runs first.

    Args:
        algo_params (dict, None): a flat dict ``{hp_name: HyperParameter}``; None: the block's
            defaults (:meth:`default_algo_params`).  A partial dict overrides those defaults and
            keeps the others (see :meth:`set_params`); a key the block does not take is refused.
        (and the :class:`Block` arguments: ``log_mode``, ``checkpoint_log_path``, ``verbosity``,
        ``n_jobs``, ``job_type`` by keyword, passed on as ``**unit_args``)

    Raises:
        ArloTypeError: ``algo_params`` is not None or a dict (the message names the block and
            ``algo_params``), or holds something other than HyperParameter objects.
        ArloValueError: a key the block does not take (not a default, not in :attr:`extra_params`),
            with the closest valid names; blocks with ``accepts_extra_params`` check their extra
            keys themselves before any work.
        ArloTypeError: a subclass that leaves its work undefined (no ``stage_function`` and no
            ``plan_nodes()`` of its own, e.g. an empty subclass of a block base): the message names
            what to implement (see :meth:`undefined_algorithm`).
    """

    def __init__(self, eval_metric, obj_name, seeder: int = 2, algo_params=None, **unit_args) -> None:
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, **unit_args)
        if algo_params is not None and not isinstance(algo_params, dict):
            raise ArloTypeError(f"Block '{obj_name}' ({type(self).__name__}): 'algo_params' must be None or a flat "
                                f"dict {{hp_name: HyperParameter}}, got {type(algo_params).__name__} "
                                f"{algo_params!r:.80}.")
        missing = self.undefined_algorithm()
        if missing:
            raise ArloTypeError(f"Block '{obj_name}' ({type(self).__name__}) cannot be built: {missing}")
        self._init_params(algo_params)

    def undefined_algorithm(self) -> str | None:
        """What this block's class still has to implement before it can do any work, as a sentence
        naming it, or None when nothing is missing.

        The four kinds themselves are not checked (they are the bases a block subclasses).  A subclass
        must set ``stage_function = staticmethod(my_stage)`` unless it overrides ``plan_nodes()``;
        block bases with more needs (the online MushroomRL base: the loop hyper-parameters) extend this.
        """
        # by names, not by the classes: a block is hashed by its code, which must not reach the engine's
        plan_owner = next(c for c in type(self).__mro__ if "plan_nodes" in c.__dict__)
        defined = self.stage_function is not None or plan_owner.__module__ != "arlo_dag.engine.block"
        if defined or type(self).__module__ == "arlo_dag.blocks.kinds":  # the kinds themselves
            return None
        return ("its class defines no algorithm. Set the class attribute 'stage_function = "
                "staticmethod(my_stage)', where my_stage(params, data, env, seed) returns a BlockOutput (params: "
                "the hyper-parameter values of default_algo_params() and the block_* settings), or override "
                "plan_nodes(ctx). CONTRIBUTING.md shows the smallest working block.")

    def _init_params(self, algo_params) -> None:
        """Set the block's parameters at construction (the automatic blocks, whose parameters are a
        tuner dictionary, set theirs in their own constructor instead)."""
        self.set_params(self.default_algo_params() if algo_params is None else algo_params)

    # Names of hyper-parameters the block takes besides those of default_algo_params() (optional ones).
    extra_params = ()
    # True: the block takes keys beyond its defaults and checks them itself before any work (FQI: the
    # keyword arguments of its regressor, checked against the regressor's signature in check_inputs).
    accepts_extra_params = False
    # Other names ARLO's code takes for some hyper-parameters, {other name: this block's name} (DQN's
    # 'class' for 'optimizer'): set_params() files a value given under such a name under the block's own.
    param_aliases: dict[str, str] = {}

    def default_algo_params(self) -> dict[str, Any]:
        """The block's default hyper-parameters (``{}`` for blocks without any)."""
        return {}

    def valid_param_names(self) -> set[str] | None:
        """The ``algo_params`` keys this block takes: its defaults' names and :attr:`extra_params`, or
        None when any key is taken (:attr:`accepts_extra_params`, or a block that declares no defaults
        and reads what it is given)."""
        if self.accepts_extra_params:
            return None
        names = set(self.default_algo_params())
        if not names:
            return None
        return names | set(self.extra_params)

    def valid_param_names_for(self, new_params: dict[str, Any]) -> set[str] | None:
        """The keys this block takes in ``new_params`` (default :meth:`valid_param_names`); a block
        whose valid keys depend on a value given (GPOMDP: its optimizer's keyword arguments) overrides
        this."""
        return self.valid_param_names()

    def _resolve_aliases(self, new_params):
        """``new_params`` with every key of :attr:`param_aliases` renamed to the block's own name (the
        hyper-parameter object is kept as given).

        Raises:
            ArloValueError: a value given under both names (``'class'`` and ``'optimizer'``).
        """
        aliases = type(self).param_aliases
        if not aliases or not any(k in aliases for k in new_params):
            return new_params
        out = {}
        for key, value in new_params.items():
            own = aliases.get(key, key)
            if own != key and own in new_params:
                raise ArloValueError(f"Block '{self.obj_name}' ({type(self).__name__}): 'algo_params' gives both "
                                     f"{key!r} and {own!r}, two names of one hyper-parameter; give one of them.")
            out[own] = value
        return out

    def _check_param_names(self, new_params):
        """Raise ArloValueError on a key of ``new_params`` this block does not take (a typo such as
        ``'actor_lrr'``), naming the block, the key and the closest valid names (ARLO's other names
        of :attr:`param_aliases` included)."""
        valid = self.valid_param_names_for(new_params)
        if valid is None:
            return
        unknown = [k for k in new_params if k not in valid]
        if not unknown:
            return
        parts = []
        for key in unknown:
            close = difflib.get_close_matches(str(key), sorted(valid | set(type(self).param_aliases)), n=3,
                                              cutoff=0.6)
            parts.append(f"{key!r}" + (f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""))
        raise ArloValueError(f"Block '{self.obj_name}' ({type(self).__name__}): unknown 'algo_params' key(s) "
                             f"{', '.join(parts)}; it takes {sorted(valid)}.")

    def defaults_for(self, new_params: dict[str, Any]) -> dict[str, Any]:
        """The defaults that :meth:`set_params` merges ``new_params`` into (override to drop some:
        FQI drops XGBoost's own defaults when ``new_params`` picks another regressor)."""
        return self.default_algo_params()

    def set_params(self, new_params: dict[str, Any]) -> bool:
        """Set the hyper-parameters; keys missing from ``new_params`` take the block's defaults.

        So ``algo_params={'n_iterations': Integer(...)}`` overrides one default and keeps the others,
        online and offline alike (the block builds what it is not given, e.g. FQI's
        ε-greedy policy).

        A key the block does not take is refused here, before any work (see
        :meth:`valid_param_names`).  A key of :attr:`param_aliases` (a name ARLO's code uses for
        one of the block's hyper-parameters) is filed under the block's own name.

        Raises:
            ArloTypeError: ``new_params`` is not a flat dict of HyperParameter objects.
            ArloValueError: a key the block does not take; the message names the block, the key and
                the closest valid names.  A value given under both an alias and the block's own name.
        """
        if isinstance(new_params, dict):
            new_params = self._resolve_aliases(new_params)
            self._check_param_names(new_params)
            new_params = {**self.defaults_for(new_params), **new_params}
        return super().set_params(new_params)

    def _walk_dict_to_flatten_it(self, structured_dict, dict_to_fill):
        """The ARLO reference's helper: copy the leaves of a nested dict into ``dict_to_fill``."""
        for key, value in structured_dict.items():
            if isinstance(value, dict):
                self._walk_dict_to_flatten_it(value, dict_to_fill)
            else:
                dict_to_fill[key] = value
        return dict_to_fill

    def _select_current_actual_value_from_hp_classes(self, params_structured_dict):
        """The ARLO reference's helper: ``{name: hp.current_actual_value}`` of a (possibly
        nested) dict of hyper-parameters."""
        flat = self._walk_dict_to_flatten_it(params_structured_dict, {})
        return {k: v.current_actual_value for k, v in flat.items()}

    def pre_learn_check(self, train_data=None, env=None) -> bool:
        """:meth:`Block.pre_learn_check`, then the hyper-parameters and the entering dataset.

        Raises (besides Block's):
            ArloValueError: a default hyper-parameter is missing from ``algo_params`` (assigned
                directly, or dropped by a ``set_params`` override); the message names the block, the
                missing names and those it has.
            DataSetError: ``train_data`` holds no samples, or its columns do not fit its own spaces.
        """
        self._check_hyperparameters_present()
        super().pre_learn_check(train_data=train_data, env=env)
        _check_dataset_usable(self, train_data)
        return True

    def _check_hyperparameters_present(self):
        if not self.is_parametrised or not isinstance(self.algo_params, dict):
            return
        missing = sorted(set(self.defaults_for(self.algo_params)) - set(self.algo_params))
        if missing:
            raise ArloValueError(f"Block '{self.obj_name}' ({type(self).__name__}): hyper-parameter(s) {missing} "
                                 f"missing from 'algo_params' (it has {sorted(self.algo_params)}); pass them, or "
                                 "use set_params(), which fills in the defaults.")


def _check_dataset_usable(block, train_data):
    """Raise DataSetError when ``train_data`` (a TabularDataSet) is empty or inconsistent with its spaces."""
    if not isinstance(train_data, TabularDataSet):  # None, or the stand-in of a dataset not generated yet
        return
    if len(train_data) == 0:
        raise DataSetError(f"Block '{block.obj_name}' ({type(block).__name__}): 'train_data' "
                           f"('{train_data.obj_name}') holds no samples.")
    try:
        train_data.check_consistency()
    except DataSetError as exc:
        raise DataSetError(f"Block '{block.obj_name}' ({type(block).__name__}): 'train_data' cannot be used: "
                           f"{exc}") from exc


class DataGeneration(_BlockKind):
    """An environment enters, a dataset exits.  Offline pipelines only; needs ``env``."""

    capabilities = Capabilities(online=False, offline=True)
    generates_data: bool = True

    def check_inputs(self, train_data: BaseDataSet | None, env: Any) -> None:
        if env is None:
            raise ArloValueError(f"DataGeneration block '{self.obj_name}' needs an 'env' and got None.")


class DataPreparation(_BlockKind):
    """A dataset enters, a dataset exits.  Offline pipelines only; needs ``train_data``."""

    capabilities = Capabilities(online=False, offline=True)

    def check_inputs(self, train_data: BaseDataSet | None, env: Any) -> None:
        if train_data is None:
            raise ArloValueError(f"DataPreparation block '{self.obj_name}' needs 'train_data' and got None.")


class FeatureEngineering(_BlockKind):
    """A dataset and/or an environment enter, modified ones exit.

    Online it needs ``env``; offline it needs ``train_data``.
    """

    capabilities = Capabilities(online=True, offline=True)

    def check_inputs(self, train_data: BaseDataSet | None, env: Any) -> None:
        if self.pipeline_type == "online" and env is None:
            raise ArloValueError(f"FeatureEngineering block '{self.obj_name}' in an online pipeline needs an 'env'.")
        if self.pipeline_type == "offline" and train_data is None:
            raise ArloValueError(f"FeatureEngineering block '{self.obj_name}' in an offline pipeline needs "
                                 "'train_data'.")


class ModelGeneration(_BlockKind):
    """A dataset and/or an environment enter, a policy exits.

    The MDP information comes from the upstream stage's output, so calling
    :meth:`full_block_instantiation` first is not needed (it is kept for the reference's scripts).
    Offline it needs ``train_data``, online an ``env``.

    Args:
        regressor_type (str, 'action_regressor'): 'action_regressor', 'q_regressor' or
            'generic_regressor'.
        (and the :class:`_BlockKind` arguments: ``algo_params`` merged into the defaults)

    Members:
        fully_instantiated (bool, False): True once :meth:`full_block_instantiation` was called.
        info_MDP (mushroom_rl MDPInfo, None): what :meth:`full_block_instantiation` was given.

    Raises:
        ArloValueError: on an unknown ``regressor_type``.
    """

    def __init__(self, eval_metric: Metric, obj_name: str, regressor_type: str = "action_regressor", seeder: int = 2,
                 algo_params: dict[str, Any] | None = None,
                 **unit_args: Any) -> None:
        if regressor_type not in REGRESSOR_TYPES:
            raise ArloValueError(f"ModelGeneration block '{obj_name}': 'regressor_type' must be one of "
                                 f"{REGRESSOR_TYPES}, got {regressor_type!r}.")
        self.regressor_type = regressor_type
        self.fully_instantiated = False
        self.info_MDP = None
        self._standalone_inputs: tuple[bool, bool] | None = None
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, algo_params=algo_params,
                         **unit_args)

    def full_block_instantiation(self, info_MDP: Any) -> bool:
        """The reference's second initialisation step (after the MDP is known): record ``info_MDP`` and set the
        hyper-parameters (the defaults when ``algo_params`` is None).

        arlo_dag reads the spaces from the data or environment that reaches the block, so this is
        optional; ``learn()`` refuses data whose spaces differ from a recorded ``info_MDP``.

        Args:
            info_MDP (mushroom_rl.core.MDPInfo): observation space, action space, gamma, horizon.

        Returns:
            bool: True.

        Raises:
            ArloTypeError: ``info_MDP`` is not an MDPInfo (or an object with its four members).
        """
        if not all(hasattr(info_MDP, k) for k in ("observation_space", "action_space", "gamma", "horizon")):
            raise ArloTypeError(f"Block '{self.obj_name}' ({type(self).__name__}): 'info_MDP' must be a "
                                f"mushroom_rl MDPInfo, got {type(info_MDP).__name__}.")
        self.info_MDP = info_MDP
        self.set_params(self.default_algo_params() if self.algo_params is None else self.algo_params)
        self.fully_instantiated = True
        return True

    def construct_policy(self, policy: Any, regressor_type: str, approximator: Any = None) -> BasePolicy:
        """The :class:`~arlo_dag.BasePolicy` of ``policy`` and ``approximator``.

        Args:
            policy: a MushroomRL policy, or any object with ``draw_action(state)``.
            regressor_type (str): 'action_regressor', 'q_regressor' or 'generic_regressor'.
            approximator (None): anything with ``predict()`` on one or many samples; with it the
                policy can be evaluated in batch (see :class:`~arlo_dag.DiscountedReward`).

        Returns:
            BasePolicy: named ``<obj_name>_policy``, with this block's unit arguments (seeder, logging,
            verbosity, jobs).

        Raises:
            ArloValueError: an unknown ``regressor_type``, a policy without ``draw_action`` or an
                approximator without ``predict`` (the message names the block).
        """
        try:
            return BasePolicy(policy=policy, regressor_type=regressor_type, approximator=approximator,
                              obj_name=f"{self.obj_name}_policy", **self.unit_args())
        except ArloValueError as exc:
            raise ArloValueError(f"Block '{self.obj_name}' ({type(self).__name__}): construct_policy(): {exc}") from exc

    def stage_settings(self) -> dict[str, Any]:
        return {**super().stage_settings(), "block_regressor_type": self.regressor_type}

    def check_inputs(self, train_data: BaseDataSet | None, env: Any) -> None:
        """Offline: ``train_data`` needed; online: ``env`` needed.  When both are given, or an
        ``info_MDP`` was recorded, their spaces must agree (a GridWorld dataset with a CarOnHill env
        is refused here, not after training).

        Raises:
            ArloValueError: a missing input.
            CapabilityError: the spaces of ``train_data`` and ``env`` (or ``info_MDP``) differ.
        """
        if self.pipeline_type == "offline" and train_data is None:
            raise ArloValueError(f"ModelGeneration block '{self.obj_name}' in an offline pipeline needs 'train_data'.")
        if self.pipeline_type == "online" and env is None:
            raise ArloValueError(f"ModelGeneration block '{self.obj_name}' in an online pipeline needs an 'env'.")
        if train_data is not None and env is not None:
            _check_same_spaces(self, "'train_data'", train_data, "'env'", env_info(env))
        if self.info_MDP is not None:
            given = train_data if train_data is not None else (None if env is None else env_info(env))
            if given is not None:
                _check_same_spaces(self, "the input", given, "'info_MDP' (full_block_instantiation)", self.info_MDP)

    def learn(self, train_data: BaseDataSet | None = None, env: Any = None, **kwargs: Any) -> Any:
        """Learn on the inputs (see :meth:`arlo_dag.Block.learn`) and evaluate the output with the
        block's metric when the inputs allow it.

        An offline block given only ``train_data`` and a metric that needs an environment
        fits and returns the policy, without ``policy_eval``.
        """
        self._standalone_inputs = (train_data is not None, env is not None)
        try:
            return super().learn(train_data=train_data, env=env, **kwargs)
        finally:
            self._standalone_inputs = None

    def _evaluation_metric(self):
        metric = self.eval_metric
        if not metric.can_evaluate:
            return None
        if self._standalone_inputs is not None:
            has_data, has_env = self._standalone_inputs
            if (metric.requires_env and not has_env) or (metric.requires_dataset and not has_data):
                return None  # fit and return the policy: nothing to evaluate it on
        return metric


def _space_summary(space):
    if is_discrete(space):
        return ("Discrete", int(space.n))
    return ("Box", tuple(int(d) for d in space.shape))


def _check_same_spaces(block, what_a, a, what_b, b):
    """Raise CapabilityError when ``a`` and ``b`` (datasets, MDPInfo) have different kinds or shapes
    of observation or action space (bounds may differ)."""
    for member in ("observation_space", "action_space"):
        sa, sb = _space_summary(getattr(a, member)), _space_summary(getattr(b, member))
        if sa != sb:
            raise CapabilityError(f"Block '{block.obj_name}' ({type(block).__name__}): {what_a} and {what_b} have "
                                  f"different {member}s: {sa[0]}{sa[1:]} vs {sb[0]}{sb[1:]} (is the dataset from "
                                  "another environment?).")


BLOCK_KINDS = (DataGeneration, DataPreparation, FeatureEngineering, ModelGeneration)


def kind_of(block: Any) -> type[Block] | None:
    """The kind class (one of BLOCK_KINDS) a block belongs to, or None."""
    for kind in BLOCK_KINDS:
        if isinstance(block, kind):
            return kind
    return None
