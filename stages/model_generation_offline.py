"""Offline model generation blocks (§15) wrapping MushroomRL's batch algorithms."""

import copy

import numpy as np
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import Parameter
from xgboost import XGBRegressor

from arlo_dag import (BasePolicy, BlockOutput, Capabilities, Categorical, Integer, ModelGeneration, Real, stage)
from arlo_dag.errors import ArloTypeError, ArloValueError, StageError

from .approximators import approximator_spec

__all__ = ["ModelGenerationMushroomOffline", "ModelGenerationMushroomOfflineFQI", "fqi_stage",
           "q_approximator_params", "seed_global_generators"]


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

    def __init__(self, eval_metric, obj_name, regressor_type="action_regressor", n_train_samples=None, seeder=2,
                 algo_params=None, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process"):
        if n_train_samples is None:
            n_train_samples = Integer(hp_name="n_train_samples", current_actual_value=10000,
                                      range_of_values=[100, 1000000], obj_name=f"n_train_samples_{obj_name}")
        if not isinstance(n_train_samples, Integer):
            raise ArloTypeError(f"Block '{obj_name}': 'n_train_samples' must be an Integer hyper-parameter.")
        self.n_train_samples = n_train_samples
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, regressor_type=regressor_type, seeder=seeder,
                         algo_params=algo_params, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type)

    def get_params(self):
        return {**super().get_params(), "n_train_samples": copy.deepcopy(self.n_train_samples)}

    def set_params(self, new_params):
        new_params = dict(new_params)
        if "n_train_samples" in new_params:
            self.n_train_samples = copy.deepcopy(new_params.pop("n_train_samples"))
        return super().set_params(new_params)


@stage(version="1")
def fqi_stage(params, data, env, seed):
    """Fitted Q-Iteration (MushroomRL's ``FQI``) on ``data``; returns the greedy policy.

    ``params`` holds the hyper-parameter values: 'policy', 'approximator', 'n_iterations' and the
    approximator's own parameters (every other key not starting with ``block_``).
    """
    from mushroom_rl.algorithms.value import FQI

    seed_global_generators(seed)
    name = params["block_obj_name"]
    reserved = {"policy", "approximator", "n_iterations", "n_train_samples"}
    model_params = {k: v for k, v in params.items() if k not in reserved and not k.startswith("block_")}
    approx_cls, approx_params = approximator_spec(params["approximator"], model_params)
    approx_params.update(q_approximator_params(params["block_regressor_type"], data, name))
    policy = copy.deepcopy(params["policy"])
    agent = FQI(data.info, policy, approx_cls, n_iterations=int(params["n_iterations"]),
                approximator_params=approx_params, quiet=True)
    agent.fit(data.dataset)
    check = agent.approximator.predict(data.get_states()[: min(len(data), 256)])
    if not np.all(np.isfinite(check)):
        raise StageError(f"FQI block '{name}' learnt a Q-function that predicts NaN or inf.")
    out_policy = BasePolicy(policy=agent.policy, regressor_type=params["block_regressor_type"],
                            approximator=agent.approximator, obj_name=f"{name}_policy")
    return BlockOutput(obj_name=name, train_data=data, env=env, policy=out_policy)


class ModelGenerationMushroomOfflineFQI(ModelGenerationMushroomOffline):
    """Fitted Q-Iteration (§15.2) with an XGBoost regressor by default.

    Args:
        algo_params (dict, None): flat dict of hyper-parameters; default ``policy`` EpsGreedy(0),
            ``approximator`` XGBRegressor, ``n_iterations`` 10, ``n_estimators`` 300, ``subsample`` 0.8,
            ``colsample_bytree`` 0.3, ``colsample_bylevel`` 0.7, ``learning_rate`` 0.08, ``verbosity`` 0,
            ``random_state`` 3, ``n_jobs`` 1.  Any scikit-learn regressor works as ``approximator``
            with its own parameters as the other entries.
        regressor_type (str, 'action_regressor'): or 'q_regressor' (needs a multi-output regressor).
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    stage_function = staticmethod(fqi_stage)

    def default_algo_params(self):
        n = self.obj_name

        def hp(cls, name, value, **kw):
            return cls(hp_name=name, current_actual_value=value, obj_name=f"{name}_{n}", **kw)

        return {
            "policy": hp(Categorical, "policy", EpsGreedy(epsilon=Parameter(value=0))),
            "approximator": hp(Categorical, "approximator", XGBRegressor),
            "n_iterations": hp(Integer, "n_iterations", 10, range_of_values=[1, 1000]),
            "n_estimators": hp(Integer, "n_estimators", 300, range_of_values=[2, 1000]),
            "subsample": hp(Real, "subsample", 0.8, range_of_values=[0.1, 1.0]),
            "colsample_bytree": hp(Real, "colsample_bytree", 0.3, range_of_values=[0.1, 1.0]),
            "colsample_bylevel": hp(Real, "colsample_bylevel", 0.7, range_of_values=[0.1, 1.0]),
            "learning_rate": hp(Real, "learning_rate", 0.08, range_of_values=[1e-4, 1.0]),
            "verbosity": hp(Integer, "verbosity", 0),
            "random_state": hp(Integer, "random_state", 3),
            "n_jobs": hp(Integer, "n_jobs", 1),
        }
