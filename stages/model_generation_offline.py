"""Offline model generation blocks (§15) wrapping MushroomRL's batch algorithms."""

import copy
import functools

import numpy as np
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import Parameter
from xgboost import XGBRegressor

from arlo_dag import BasePolicy, BlockOutput, Capabilities, Categorical, Integer, ModelGeneration, Real, stage
from arlo_dag.core.errors import ArloTypeError, ArloValueError, StageError

from .approximators import BASIS_TYPES, FeaturesApproximator, approximator_spec, build_features

__all__ = ["ModelGenerationMushroomOffline", "ModelGenerationMushroomOfflineFQI",
           "ModelGenerationMushroomOfflineDoubleFQI", "ModelGenerationMushroomOfflineLSPI", "fqi_stage",
           "double_fqi_stage", "lspi_stage", "q_approximator_params", "seed_global_generators",
           "check_regressor_class", "check_estimator_keywords", "estimator_arguments"]

# The regressor types MushroomRL's batch TD algorithms (FQI, DoubleFQI, LSPI) work with: they need
# the Q-value of every action; a 'generic_regressor' cannot give it.
OFFLINE_REGRESSOR_TYPES = ("action_regressor", "q_regressor")

# The keys of an FQI / DoubleFQI algo_params that are the algorithm's own; every other key is an
# argument of the approximator.
FQI_ALGORITHM_KEYS = ("policy", "approximator", "n_iterations")


def seed_global_generators(seed):
    """MushroomRL draws from numpy's (and torch's) global generators: seed them for the stage."""
    np.random.seed(seed % 2**32)
    try:
        import torch

        torch.manual_seed(seed)
    except ImportError:  # pragma: no cover
        pass


def q_approximator_params(regressor_type, data, block_name):
    """MushroomRL ``Regressor`` shapes for a Q-function on ``data``'s spaces.

    Raises:
        ArloValueError: 'generic_regressor' (a Q-iteration needs Q-values for every action).
    """
    n_actions = int(data.action_space.n)
    input_shape = tuple(data.observation_space.shape)
    if regressor_type == "action_regressor":
        return {"input_shape": input_shape, "n_actions": n_actions, "output_shape": (1,)}
    if regressor_type == "q_regressor":
        return {"input_shape": input_shape, "n_actions": n_actions, "output_shape": (n_actions,)}
    raise ArloValueError(f"Block '{block_name}': regressor_type {regressor_type!r} cannot represent the Q-function "
                         "of every action; use 'action_regressor' or 'q_regressor'.")


class ModelGenerationMushroomOffline(ModelGeneration):
    """Common parts of the offline MushroomRL blocks (§15.1).

    Args:
        n_train_samples (Integer, None): used by the ``LoadDifferentSizeForEachBlock`` input loaders;
            default ``Integer(10000, range [100, 1000000])``.  It is part of :meth:`get_params`, so a
            tuner can tune it.
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    supported_regressor_types = OFFLINE_REGRESSOR_TYPES

    def __init__(self, eval_metric, obj_name, regressor_type="action_regressor", n_train_samples=None, seeder=2,
                 algo_params=None, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process"):
        """Raises: ArloValueError on a ``regressor_type`` this algorithm cannot use ('generic_regressor'
        or an unknown one); ArloTypeError when ``n_train_samples`` is not an Integer."""
        if n_train_samples is None:
            n_train_samples = Integer(hp_name="n_train_samples", current_actual_value=10000,
                                      range_of_values=[100, 1000000], obj_name=f"n_train_samples_{obj_name}")
        if not isinstance(n_train_samples, Integer):
            raise ArloTypeError(f"Block '{obj_name}': 'n_train_samples' must be an Integer hyper-parameter.")
        self.n_train_samples = n_train_samples
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, regressor_type=regressor_type, seeder=seeder,
                         algo_params=algo_params, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type)
        self._check_regressor_type()

    def _check_regressor_type(self):
        if self.regressor_type not in self.supported_regressor_types:
            raise ArloValueError(f"Block '{self.obj_name}' ({type(self).__name__}): regressor_type "
                                 f"{self.regressor_type!r} is not supported; use one of "
                                 f"{self.supported_regressor_types} (the algorithm needs the Q-value of every "
                                 "action).")

    def check_inputs(self, train_data, env):
        """Besides the kind's checks: the regressor type, and the hyper-parameters every offline
        algorithm reads (``policy``; :attr:`positive_int_params`), before any work.

        Raises:
            ArloValueError: an unsupported ``regressor_type``; an iteration count below 1.
            ArloTypeError: a ``policy`` that is not a MushroomRL TD policy (EpsGreedy, Boltzmann...).
        """
        super().check_inputs(train_data, env)
        self._check_regressor_type()
        self._check_policy()
        for name in self.positive_int_params:
            self._check_positive_int(name)

    # the integer hyper-parameters that must be >= 1
    positive_int_params = ()

    def _value(self, name):
        hp = self.algo_params.get(name)
        return getattr(hp, "current_actual_value", hp)

    def _check_policy(self):
        from mushroom_rl.policy import TDPolicy

        policy = self._value("policy")
        if not isinstance(policy, TDPolicy):
            raise ArloTypeError(f"Block '{self.obj_name}' ({type(self).__name__}): hyper-parameter 'policy' must be a "
                                "MushroomRL TD policy object, e.g. EpsGreedy(epsilon=Parameter(value=0)), got "
                                f"{type(policy).__name__} {policy!r:.60}.")

    def _check_positive_int(self, name):
        value = self._value(name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ArloValueError(f"Block '{self.obj_name}' ({type(self).__name__}): hyper-parameter '{name}' must be "
                                 f"an int >= 1, got {value!r}.")

    def _hp(self, cls, name, value, **kw):
        """A default hyper-parameter ``cls`` named ``name`` with ``value``, owned by this block."""
        return cls(hp_name=name, current_actual_value=value, obj_name=f"{name}_{self.obj_name}", **kw)

    def get_params(self):
        return {**super().get_params(), "n_train_samples": copy.deepcopy(self.n_train_samples)}

    def set_params(self, new_params):
        new_params = dict(new_params)
        if "n_train_samples" in new_params:
            self.n_train_samples = copy.deepcopy(new_params.pop("n_train_samples"))
        return super().set_params(new_params)


def check_regressor_class(approximator, block_name, block_class):
    """Raise ArloTypeError unless ``approximator`` is a regressor class (``fit`` and ``predict``), a
    ``functools.partial`` of one (``partial(ExtraTreesRegressor, max_depth=3)``) or a torch module class."""
    while isinstance(approximator, functools.partial):
        approximator = approximator.func
    ok = isinstance(approximator, type) and (
        (hasattr(approximator, "fit") and hasattr(approximator, "predict"))
        or approximator.__module__.startswith("torch"))
    if not ok:
        raise ArloTypeError(f"Block '{block_name}' ({block_class}): hyper-parameter 'approximator' must be a "
                            "regressor class with fit() and predict() (e.g. XGBRegressor, ExtraTreesRegressor), "
                            f"got {type(approximator).__name__} {approximator!r:.60}.")


def estimator_arguments(cls):
    """``(names, open)``: the keyword arguments ``cls(...)`` takes, and whether it also takes any
    other keyword (``**kwargs``, as XGBoost's regressors do)."""
    import inspect

    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # a builtin or extension class without a signature
        return set(), True
    names = {p.name for p in sig.parameters.values()
             if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    is_open = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    if is_open and hasattr(cls, "get_params"):
        try:
            names |= set(cls().get_params())
        except Exception:  # a class that cannot be built without arguments: its signature is all we know
            pass
    return names, is_open


def check_estimator_keywords(approximator, keys, block_name, block_class):
    """Raise ArloValueError when a key of ``keys`` is not an argument of the ``approximator`` class.

    For a class that takes ``**kwargs`` (XGBoost), only a key close to a known argument is refused
    (a typo such as ``n_estimator``): others may be genuine pass-through parameters.  Torch modules
    are not checked.
    """
    import difflib

    if not isinstance(approximator, type) or approximator.__module__.startswith("torch"):
        return
    names, is_open = estimator_arguments(approximator)
    if not names:
        return
    for key in keys:
        if key in names:
            continue
        close = difflib.get_close_matches(key, sorted(names), n=3, cutoff=0.8 if is_open else 0.6)
        if is_open and not close:
            continue
        hint = f"; did you mean {close}?" if close else ""
        raise ArloValueError(f"Block '{block_name}' ({block_class}): 'algo_params' key {key!r} is not an argument "
                             f"of the approximator {approximator.__name__}{hint} (its arguments: "
                             f"{sorted(names)}).")


def _model_params(params, reserved):
    return {k: v for k, v in params.items() if k not in reserved and not k.startswith("block_")}


def check_finite_q(approximator, states, algo, name):
    """Raise :class:`StageError` when the learnt Q-function predicts NaN or inf on ``states``."""
    check = np.asarray(approximator.predict(states[: min(len(states), 256)]), dtype=float)
    if not np.all(np.isfinite(check)):
        raise StageError(f"{algo} block '{name}' learnt a Q-function that predicts NaN or inf (check the rewards, "
                         "the regressor and its parameters).")


def check_finite_data(data, algo, name):
    """Raise :class:`StageError` before learning when the dataset holds NaN or inf."""
    for col, arr in zip(("states", "actions", "rewards", "next_states"), data.parse_data()[:4]):
        if not np.all(np.isfinite(np.asarray(arr, dtype=float))):
            raise StageError(f"{algo} block '{name}': the dataset's {col} hold NaN or inf; learning would produce "
                             "NaN.")


def _q_policy_output(name, regressor_type, policy, approximator, data, env):
    out_policy = BasePolicy(policy=policy, regressor_type=regressor_type, approximator=approximator,
                            obj_name=f"{name}_policy")
    return BlockOutput(obj_name=name, train_data=data, env=env, policy=out_policy)


def _fit_fitted_q(agent_cls, algo, params, data, env):
    """Fit MushroomRL's ``agent_cls`` (``FQI`` or ``DoubleFQI``, named ``algo`` in errors) on ``data``.

    The shared body of :func:`fqi_stage` and :func:`double_fqi_stage` (after seeding).

    Raises:
        StageError: NaN/inf in the data or in the learnt Q-function.
    """
    name = params["block_obj_name"]
    check_finite_data(data, algo, name)
    model_params = _model_params(params, {*FQI_ALGORITHM_KEYS, "n_train_samples"})
    approx_cls, approx_params = approximator_spec(params["approximator"], model_params,
                                                 params["block_regressor_type"])
    approx_params.update(q_approximator_params(params["block_regressor_type"], data, name))
    policy = copy.deepcopy(params["policy"])
    agent = agent_cls(data.info, policy, approx_cls, n_iterations=int(params["n_iterations"]),
                      approximator_params=dict(approx_params), quiet=True)
    agent.fit(data.dataset)
    check_finite_q(agent.approximator, data.get_states(), algo, name)
    return _q_policy_output(name, params["block_regressor_type"], agent.policy, agent.approximator, data, env)


@stage(version="3")
def fqi_stage(params, data, env, seed):
    """Fitted Q-Iteration (MushroomRL's ``FQI``) on ``data``; returns the greedy policy.

    ``params`` holds the hyper-parameter values: 'policy', 'approximator', 'n_iterations' and the
    approximator's own parameters (every other key not starting with ``block_``).

    Raises:
        StageError: NaN/inf in the data or in the learnt Q-function.
    """
    from mushroom_rl.algorithms.value import FQI

    seed_global_generators(seed)
    return _fit_fitted_q(FQI, "FQI", params, data, env)


@stage(version="2")
def double_fqi_stage(params, data, env, seed):
    """Double Fitted Q-Iteration (MushroomRL's ``DoubleFQI``) on ``data``; returns the greedy policy.

    Same ``params`` as :func:`fqi_stage`.  DoubleFQI fits two Q-functions, each on one half of the
    dataset (first and second half, in order); the policy acts on their mean.

    Raises:
        StageError: NaN/inf in the data or in the learnt Q-function; fewer than 2 samples.
    """
    from mushroom_rl.algorithms.value import DoubleFQI

    seed_global_generators(seed)
    name = params["block_obj_name"]
    if len(data) < 2:
        raise StageError(f"DoubleFQI block '{name}' needs at least 2 samples (one half per Q-function).")
    return _fit_fitted_q(DoubleFQI, "DoubleFQI", params, data, env)


def lspi_features(params, data):
    """The LSPI features for ``data``'s states (see :func:`stages.approximators.build_features`).

    Box observations: the bounds are the smallest box holding every state and next state of the
    dataset (observation spaces are often unbounded); Discrete observations: one-hot features.
    """
    from arlo_dag.core.spaces import is_discrete

    if is_discrete(data.observation_space):
        return build_features(None, 1, None, None, discrete_n=int(data.observation_space.n))
    states = np.concatenate([data.get_states(), data.get_next_states()]).reshape(2 * len(data), -1)
    return build_features(params["basis"], params["n_basis_per_dim"], states.min(axis=0), states.max(axis=0))


def make_bounded_lspi(max_iterations):
    """MushroomRL's ``LSPI`` with at most ``max_iterations`` policy iterations.

    MushroomRL's LSPI iterates until the weights change by less than ``epsilon``; with function
    approximation the greedy policies may cycle and that loop never ends.  This subclass runs the
    same iteration (LSTD-Q on the greedy next actions, ``pinv`` when the matrix is singular; unlike
    MushroomRL, absorbing next states contribute no future value, as LSTD-Q requires) and
    stops after ``max_iterations`` as well.  The features are computed once, in batch.
    """
    from mushroom_rl.algorithms.value import LSPI
    from mushroom_rl.features import get_action_features
    from mushroom_rl.utils.dataset import parse_dataset

    class BoundedLSPI(LSPI):
        def fit(self, dataset, **info):
            state, action, reward, next_state, absorbing, _ = parse_dataset(dataset)
            phi_state, phi_next_state = self.phi(state), self.phi(next_state)
            n_actions = self.mdp_info.action_space.n
            phi_state_action = get_action_features(phi_state, action, n_actions)
            self.n_fit_iterations = 0
            norm = np.inf
            while norm > self._epsilon() and self.n_fit_iterations < max_iterations:
                q = self.approximator.predict(phi_next_state)
                if np.any(absorbing):
                    q *= 1 - absorbing.reshape(-1, 1)
                next_action = np.argmax(q, axis=1).reshape(-1, 1)
                phi_next = get_action_features(phi_next_state, next_action, n_actions)
                # absorbing next states have no future value
                phi_next = phi_next * (1 - absorbing.reshape(-1, 1))
                a_mat = phi_state_action.T.dot(phi_state_action - self.mdp_info.gamma * phi_next)
                b_vec = phi_state_action.T.dot(reward).reshape(-1, 1)
                old_w = self.approximator.get_weights()
                if np.linalg.matrix_rank(a_mat) == a_mat.shape[1]:
                    w = np.linalg.solve(a_mat, b_vec).ravel()
                else:
                    w = np.linalg.pinv(a_mat).dot(b_vec).ravel()
                self.approximator.set_weights(w)
                norm = np.linalg.norm(w - old_w)
                self.n_fit_iterations += 1

    return BoundedLSPI


@stage(version="1")
def lspi_stage(params, data, env, seed):
    """Least-Squares Policy Iteration (MushroomRL's ``LSPI``) on features of ``data``'s states.

    ``params``: 'policy', 'epsilon' (termination threshold on the weights' change),
    'max_iterations', 'basis', 'n_basis_per_dim'.  The policy and approximator of the output act on raw states (a
    :class:`~stages.approximators.FeaturesApproximator` carries the features).

    Raises:
        StageError: NaN/inf in the data or in the learnt Q-function.
    """
    seed_global_generators(seed)
    name = params["block_obj_name"]
    check_finite_data(data, "LSPI", name)
    LSPI = make_bounded_lspi(int(params["max_iterations"]))
    features, size = lspi_features(params, data)
    n_actions = int(data.action_space.n)
    out_shape = (1,) if params["block_regressor_type"] == "action_regressor" else (n_actions,)
    if params["block_regressor_type"] not in OFFLINE_REGRESSOR_TYPES:
        q_approximator_params(params["block_regressor_type"], data, name)  # raises the clear error
    approx_params = {"input_shape": (size,), "output_shape": out_shape, "n_actions": n_actions}
    agent = LSPI(data.info, copy.deepcopy(params["policy"]), approximator_params=approx_params,
                 epsilon=float(params["epsilon"]), features=features)
    with np.errstate(all="ignore"):
        agent.fit(data.dataset)
    q_function = FeaturesApproximator(features, agent.approximator)
    check_finite_q(q_function, data.get_states(), "LSPI", name)
    policy = copy.deepcopy(params["policy"])
    policy.set_q(q_function)
    return _q_policy_output(name, params["block_regressor_type"], policy, q_function, data, env)


class ModelGenerationMushroomOfflineFQI(ModelGenerationMushroomOffline):
    """Fitted Q-Iteration (§15.2) with an XGBoost regressor by default.

    Args:
        algo_params (dict, None): flat dict of hyper-parameters; default ``policy`` EpsGreedy(0),
            ``approximator`` XGBRegressor, ``n_iterations`` 10, ``n_estimators`` 300, ``subsample`` 0.8,
            ``colsample_bytree`` 0.3, ``colsample_bylevel`` 0.7, ``learning_rate`` 0.08, ``verbosity`` 0,
            ``random_state`` 3, ``n_jobs`` 1.  Any scikit-learn regressor works as ``approximator``
            with its own parameters as the other entries.
        regressor_type (str, 'action_regressor'): one regressor per action; or 'q_regressor' (one
            multi-output regressor for every action, see
            :class:`stages.approximators.MultiOutputQRegressor`).

    Raises:
        ArloValueError: 'generic_regressor' or an unknown ``regressor_type``.
        CapabilityError (at learn): Box action spaces or an online pipeline.
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    stage_function = staticmethod(fqi_stage)
    positive_int_params = ("n_iterations",)
    algorithm_keys = FQI_ALGORITHM_KEYS
    # keys beyond the algorithm's are keyword arguments of the regressor: check_inputs checks them
    # against the regressor's signature (check_estimator_keywords) before any work
    accepts_extra_params = True

    def default_algo_params(self):
        return {**self._algorithm_defaults(), **self._estimator_defaults()}

    def defaults_for(self, new_params):
        """A partial ``algo_params`` keeps the defaults it leaves out, except XGBoost's own arguments
        when it picks another ``approximator`` (they would be passed to that regressor)."""
        chosen = getattr(new_params.get("approximator"), "current_actual_value", XGBRegressor)
        if chosen is XGBRegressor:
            return self.default_algo_params()
        return self._algorithm_defaults()

    def check_inputs(self, train_data, env):
        """Besides :meth:`ModelGenerationMushroomOffline.check_inputs`: ``approximator`` is a regressor
        class, and every other key of ``algo_params`` is an argument it accepts.

        Raises:
            ArloTypeError: ``approximator`` is not a class with ``fit`` and ``predict``.
            ArloValueError: a key the approximator does not take (a typo such as ``n_estimator``); the
                message names the block, the key and the closest valid names.
        """
        super().check_inputs(train_data, env)
        approximator = self._value("approximator")
        check_regressor_class(approximator, self.obj_name, type(self).__name__)
        check_estimator_keywords(approximator, [k for k in self.algo_params if k not in self.algorithm_keys],
                                 self.obj_name, type(self).__name__)

    def _algorithm_defaults(self):
        hp = self._hp
        return {
            "policy": hp(Categorical, "policy", EpsGreedy(epsilon=Parameter(value=0))),
            "approximator": hp(Categorical, "approximator", XGBRegressor),
            "n_iterations": hp(Integer, "n_iterations", 10, range_of_values=[1, 1000]),
        }

    def _estimator_defaults(self):
        hp = self._hp
        return {
            "n_estimators": hp(Integer, "n_estimators", 300, range_of_values=[2, 1000]),
            "subsample": hp(Real, "subsample", 0.8, range_of_values=[0.1, 1.0]),
            "colsample_bytree": hp(Real, "colsample_bytree", 0.3, range_of_values=[0.1, 1.0]),
            "colsample_bylevel": hp(Real, "colsample_bylevel", 0.7, range_of_values=[0.1, 1.0]),
            "learning_rate": hp(Real, "learning_rate", 0.08, range_of_values=[1e-4, 1.0]),
            "verbosity": hp(Integer, "verbosity", 0),
            "random_state": hp(Integer, "random_state", 3),
            "n_jobs": hp(Integer, "n_jobs", 1),
        }


class ModelGenerationMushroomOfflineDoubleFQI(ModelGenerationMushroomOfflineFQI):
    """Double Fitted Q-Iteration (§15.3): two Q-functions, each fitted on one half of the data.

    Args:
        algo_params (dict, None): the defaults of :class:`ModelGenerationMushroomOfflineFQI`
            (``policy`` EpsGreedy(0), ``approximator`` XGBRegressor, ``n_iterations`` 10,
            ``n_estimators`` 300, ...); any scikit-learn regressor works as ``approximator``.
        regressor_type (str, 'action_regressor'): or 'q_regressor' (needs a multi-output regressor).
        n_train_samples (Integer, None): see :class:`ModelGenerationMushroomOffline`.

    Raises:
        ArloValueError: 'generic_regressor' or an unknown ``regressor_type``.
        CapabilityError (at learn): Box action spaces or an online pipeline.
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    stage_function = staticmethod(double_fqi_stage)


class ModelGenerationMushroomOfflineLSPI(ModelGenerationMushroomOffline):
    """Least-Squares Policy Iteration (§15.4) on linear features of the state.

    Args:
        algo_params (dict, None): flat dict of hyper-parameters; default ``policy`` EpsGreedy(0),
            ``epsilon`` 1e-2 (as the reference), ``max_iterations`` 50 (policy iterations at most:
            MushroomRL's loop alone may never end when greedy policies cycle), and — MushroomRL's LSPI needs features, which the
            reference leaves unset — ``basis`` 'gaussian_rbf' (Categorical of 'gaussian_rbf',
            'polynomial', 'tiles', 'identity') with ``n_basis_per_dim`` 5 (Integer in [1, 20]):
            5 Gaussian RBF centres per state dimension on the box spanned by the dataset's states,
            plus a constant.  Discrete observation spaces get one-hot features.  Keep
            ``n_basis_per_dim ** state_dim`` small: it is the number of features per action.
        regressor_type (str, 'action_regressor'): one linear model per action; 'q_regressor': one
            linear model with an output per action (same fit).
        n_train_samples (Integer, None): see :class:`ModelGenerationMushroomOffline`.

    Raises:
        ArloValueError: 'generic_regressor' or an unknown ``regressor_type``.
        CapabilityError (at learn): Box action spaces or an online pipeline.
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    stage_function = staticmethod(lspi_stage)
    positive_int_params = ("max_iterations", "n_basis_per_dim")

    def default_algo_params(self):
        hp = self._hp

        return {
            "policy": hp(Categorical, "policy", EpsGreedy(epsilon=Parameter(value=0))),
            "epsilon": hp(Real, "epsilon", 1e-2, range_of_values=[1e-6, 1.0]),
            "max_iterations": hp(Integer, "max_iterations", 50, range_of_values=[1, 1000]),
            "basis": hp(Categorical, "basis", "gaussian_rbf", possible_values=list(BASIS_TYPES)),
            "n_basis_per_dim": hp(Integer, "n_basis_per_dim", 5, range_of_values=[1, 20]),
        }

    def check_inputs(self, train_data, env):
        super().check_inputs(train_data, env)
        basis = self.algo_params.get("basis")
        if basis is not None and basis.current_actual_value not in BASIS_TYPES:
            raise ArloValueError(f"Block '{self.obj_name}' (LSPI): 'basis' must be one of {BASIS_TYPES}, got "
                                 f"{basis.current_actual_value!r}.")
