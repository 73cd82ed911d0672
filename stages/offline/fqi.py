"""Fitted Q-Iteration blocks: :class:`ModelGenerationMushroomOfflineFQI` and
:class:`ModelGenerationMushroomOfflineDoubleFQI` (MushroomRL's ``FQI`` / ``DoubleFQI`` with any
regressor class, XGBoost by default), their stages and the checks of the regressor's arguments."""

import copy
import difflib
import functools
import inspect

from arlo_dag import BasePolicy, Capabilities, Categorical, Integer, Real, stage
from arlo_dag.core.errors import ArloTypeError, ArloValueError, StageError
from arlo_dag.tuners.pruning import report_epoch

from ..common.approximators import approximator_spec
from ..common.budget_state import fit_fitted_q_iterations
from .base import ModelGenerationMushroomOffline, q_approximator_params, q_policy_output, start_q_stage

__all__ = ["ModelGenerationMushroomOfflineFQI", "ModelGenerationMushroomOfflineDoubleFQI", "fqi_stage",
           "double_fqi_stage", "check_regressor_class", "check_estimator_keywords", "estimator_arguments",
           "FQI_ALGORITHM_KEYS"]

# The keys of an FQI / DoubleFQI algo_params that are the algorithm's own; every other key is an
# argument of the approximator.
FQI_ALGORITHM_KEYS = ("policy", "approximator", "n_iterations")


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


def _is_xgb_regressor(cls):
    """True for XGBoost's ``XGBRegressor`` (told by its name and module, so XGBoost is not imported to ask)."""
    return (isinstance(cls, type) and cls.__name__ == "XGBRegressor"
            and getattr(cls, "__module__", "").partition(".")[0] == "xgboost")


def _model_params(params, reserved):
    return {k: v for k, v in params.items() if k not in reserved and not k.startswith("block_")}


def _fit_fitted_q(agent_cls, algo, params, data, env, seed, context=None):
    """Fit MushroomRL's ``agent_cls`` (``FQI`` or ``DoubleFQI``, named ``algo`` in errors) on ``data``.

    The shared body of :func:`fqi_stage` and :func:`double_fqi_stage`, from the seeding on.

    Raises:
        StageError: NaN/inf in the data or in the learnt Q-function.
    """
    name = start_q_stage(params, data, seed, algo)
    model_params = _model_params(params, {*FQI_ALGORITHM_KEYS, "n_train_samples"})
    approx_cls, approx_params = approximator_spec(params["approximator"], model_params,
                                                 params["block_regressor_type"])
    approx_params.update(q_approximator_params(params["block_regressor_type"], data, name))
    policy = copy.deepcopy(params["policy"])
    agent = agent_cls(data.info, policy, approx_cls, n_iterations=int(params["n_iterations"]),
                      approximator_params=dict(approx_params), quiet=True)
    # one iteration at a time, each a budget point (resumed from the largest stored one)
    n_iterations = int(params["n_iterations"])

    def report(done, fitted):  # each iteration's policy to a tuning's pruner (nothing happens outside one)
        if env is not None:
            report_epoch(done, BasePolicy(policy=fitted.policy, regressor_type=params["block_regressor_type"],
                                          approximator=fitted.approximator, obj_name=f"{name}_policy"),
                         env, n_epochs=n_iterations)

    agent = fit_fitted_q_iterations(agent, data.dataset, n_iterations, context, on_iteration=report)
    return q_policy_output(name, algo, params["block_regressor_type"], agent.policy, agent.approximator, data, env)


@stage(version="4")
def fqi_stage(params, data, env, seed, context=None):
    """Fitted Q-Iteration (MushroomRL's ``FQI``) on ``data``; returns the greedy policy.

    ``params`` holds the hyper-parameter values: 'policy', 'approximator', 'n_iterations' and the
    approximator's own parameters (every other key not starting with ``block_``); ``context`` (a
    StageContext, None) its budget continuation.

    Raises:
        StageError: NaN/inf in the data or in the learnt Q-function.
    """
    from mushroom_rl.algorithms.value import FQI

    return _fit_fitted_q(FQI, "FQI", params, data, env, seed, context)


@stage(version="3")
def double_fqi_stage(params, data, env, seed, context=None):
    """Double Fitted Q-Iteration (MushroomRL's ``DoubleFQI``) on ``data``; returns the greedy policy.

    Same ``params`` as :func:`fqi_stage`.  DoubleFQI fits two Q-functions, each on one half of the
    dataset (first and second half, in order); the policy acts on their mean.

    Raises:
        StageError: NaN/inf in the data or in the learnt Q-function; fewer than 2 samples.
    """
    from mushroom_rl.algorithms.value import DoubleFQI

    if len(data) < 2:
        raise StageError(f"DoubleFQI block '{params['block_obj_name']}' needs at least 2 samples (one half per "
                         "Q-function).")
    return _fit_fitted_q(DoubleFQI, "DoubleFQI", params, data, env, seed, context)


class ModelGenerationMushroomOfflineFQI(ModelGenerationMushroomOffline):
    """Fitted Q-Iteration with an XGBoost regressor by default.

    Args:
        algo_params (dict, None): flat dict of hyper-parameters; default ``policy`` EpsGreedy(0),
            ``approximator`` XGBRegressor, ``n_iterations`` 10, ``n_estimators`` 300, ``subsample`` 0.8,
            ``colsample_bytree`` 0.3, ``colsample_bylevel`` 0.7, ``learning_rate`` 0.08, ``verbosity`` 0,
            ``random_state`` 3, ``n_jobs`` 1.  Any scikit-learn regressor works as ``approximator``
            with its own parameters as the other entries.
        regressor_type (str, 'action_regressor'): one regressor per action; or 'q_regressor' (one
            multi-output regressor for every action, see
            :class:`stages.common.approximators.MultiOutputQRegressor`).

    Budget points (``n_iterations`` is the budget: a longer run continues from a stored shorter one):
    iteration ``k + 1`` reads only the regression targets computed from the Q-function of iteration
    ``k`` and the global random generators, so with a regressor whose ``fit`` starts afresh
    (scikit-learn's, XGBoost: :func:`stages.common.budget_state.fits_afresh`) the point after iteration ``k``
    holds those targets (one float per sample, ~0.4 MB for 50,000 samples) and the generators' states,
    not the forest; it continues runs with more iterations, and the fitted Q-function is stored once, as
    the output of the node at its own budget (a shorter run refits its last iteration from the point
    below it).  With a regressor trained on from its weights (torch), a ``warm_start`` one or the
    'q_regressor' adapter (fitted on its own predictions) the point holds the whole agent.

    Raises:
        ArloValueError: 'generic_regressor' or an unknown ``regressor_type``.
        CapabilityError (at learn): Box action spaces or an online pipeline.
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    stage_function = staticmethod(fqi_stage)
    positive_int_params = ("n_iterations",)
    budget_params = ("n_iterations",)  # a longer run continues from a stored shorter one (see the docstring)
    algorithm_keys = FQI_ALGORITHM_KEYS
    # keys beyond the algorithm's are keyword arguments of the regressor: check_inputs checks them
    # against the regressor's signature (check_estimator_keywords) before any work
    accepts_extra_params = True

    def default_algo_params(self):
        return {**self._algorithm_defaults(), **self._estimator_defaults()}

    def defaults_for(self, new_params):
        """A partial ``algo_params`` keeps the defaults it leaves out, except XGBoost's own arguments
        when it picks another ``approximator`` (they would be passed to that regressor)."""
        chosen = getattr(new_params.get("approximator"), "current_actual_value", None)
        if chosen is None or _is_xgb_regressor(chosen):
            return {**self._algorithm_defaults(given=new_params), **self._estimator_defaults()}
        return self._algorithm_defaults(given=new_params)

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

    def _algorithm_defaults(self, given=()):
        """The algorithm's defaults; those named in ``given`` are left out, so a block given its own
        ``policy`` and ``approximator`` imports neither MushroomRL's policies nor XGBoost to build them."""
        hp = self._hp
        out = {}
        if "policy" not in given:
            from mushroom_rl.policy import EpsGreedy
            from mushroom_rl.utils.parameters import Parameter

            out["policy"] = hp(Categorical, "policy", EpsGreedy(epsilon=Parameter(value=0)))
        if "approximator" not in given:
            from xgboost import XGBRegressor

            out["approximator"] = hp(Categorical, "approximator", XGBRegressor)
        out["n_iterations"] = hp(Integer, "n_iterations", 10, range_of_values=[1, 1000])
        return out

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
    """Double Fitted Q-Iteration: two Q-functions, each fitted on one half of the data.

    Args:
        algo_params (dict, None): the defaults of :class:`ModelGenerationMushroomOfflineFQI`
            (``policy`` EpsGreedy(0), ``approximator`` XGBRegressor, ``n_iterations`` 10,
            ``n_estimators`` 300, ...); any scikit-learn regressor works as ``approximator``.
        regressor_type (str, 'action_regressor'): or 'q_regressor' (needs a multi-output regressor).
        n_train_samples (Integer, None): see :class:`ModelGenerationMushroomOffline`.

    Budget points as :class:`ModelGenerationMushroomOfflineFQI`'s: after iteration ``k``, the next
    regression targets of both Q-functions (each computed from both: one float per sample of its half)
    and the generators' states when the regressor fits afresh, else the whole agent.

    Raises:
        ArloValueError: 'generic_regressor' or an unknown ``regressor_type``.
        CapabilityError (at learn): Box action spaces or an online pipeline.
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    stage_function = staticmethod(double_fqi_stage)
