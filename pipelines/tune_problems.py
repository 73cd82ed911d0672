"""Small tuning problems shared by the tuning examples, the tuner tests and the tuner benchmarks.

CarOnHill → random uniform data → FQI with a small scikit-learn extra-trees regressor →
DiscountedReward (batch episodes).  Only FQI's hyper-parameters are ``to_mutate``, so a tuning of
the pipeline generates the dataset once for all trials.
"""

from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import Parameter
from sklearn.ensemble import ExtraTreesRegressor

from arlo_dag import Categorical, DiscountedReward, Integer, OfflineRLPipeline
from stages import BaseCarOnHill, DataGenerationRandomUniformPolicy, ModelGenerationMushroomOfflineFQI

__all__ = ["tunable_fqi_params", "car_on_hill_metric", "car_on_hill_env", "tunable_fqi", "tunable_offline_pipeline"]


def tunable_fqi_params(name="fqi", n_iterations=(3, 1, 8), n_estimators=(5, 2, 12), min_samples_split=(2, 2, 20),
                       to_mutate=True):
    """FQI hyper-parameters (extra-trees); each numeric one is ``(value, low, high)`` and ``to_mutate``."""

    def integer(hp_name, spec):
        value, low, high = spec
        return Integer(hp_name=hp_name, current_actual_value=value, range_of_values=[low, high],
                       to_mutate=to_mutate, obj_name=f"{hp_name}_{name}")

    return {
        "policy": Categorical(hp_name="policy", current_actual_value=EpsGreedy(epsilon=Parameter(value=0)),
                              obj_name=f"policy_{name}"),
        "approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor,
                                    obj_name=f"approximator_{name}"),
        "n_iterations": integer("n_iterations", n_iterations),
        "n_estimators": integer("n_estimators", n_estimators),
        "min_samples_split": integer("min_samples_split", min_samples_split),
        "random_state": Integer(hp_name="random_state", current_actual_value=1, obj_name=f"random_state_{name}"),
        "n_jobs": Integer(hp_name="n_jobs", current_actual_value=1, obj_name=f"n_jobs_{name}"),
    }


def car_on_hill_metric(n_episodes=5):
    return DiscountedReward(obj_name="discounted_reward", n_episodes=n_episodes, batch=True)


def car_on_hill_env(horizon=60):
    return BaseCarOnHill(obj_name="car_on_hill", horizon=horizon)


def tunable_fqi(metric, name="fqi", **kw):
    """A FQI block whose iterations, trees and split size are tuned."""
    return ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name=name, algo_params=tunable_fqi_params(name, **kw))


def tunable_offline_pipeline(metric, n_samples=600, name="tune_pipe", **kw):
    """Random data (not tuned) → tunable FQI, as one offline pipeline."""
    gen = DataGenerationRandomUniformPolicy(
        eval_metric=metric, obj_name="random_data",
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples,
                                          obj_name="n_samples")})
    return OfflineRLPipeline(list_of_block_objects=[gen, tunable_fqi(metric, **kw)], eval_metric=metric, obj_name=name)
