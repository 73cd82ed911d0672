"""The default pipeline: offline RL on MushroomRL's CarOnHill.

Random uniform data (50,000 transitions, 2 jobs) → identity data preparation → identity feature
engineering → FQI with 50 extra-trees for 20 iterations (as MushroomRL's own CarOnHill example;
the reference's XGBoost default scores 0 on this dataset) → DiscountedReward over 10 batch episodes.
About 40 s cold on 2 cores; a rerun is served from the cache.

    python -m arlo_dag run                  # this file
    python -m arlo_dag run pipelines/default.py
"""

from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import Parameter
from sklearn.ensemble import ExtraTreesRegressor

from arlo_dag import Categorical, DiscountedReward, Integer, OfflineRLPipeline
from stages import (
    BaseCarOnHill,
    DataGenerationRandomUniformPolicy,
    DataPreparationIdentity,
    FeatureEngineeringIdentity,
    ModelGenerationMushroomOfflineFQI,
)


def extra_trees_fqi_params(n_iterations=20, n_estimators=50):
    """FQI hyper-parameters with a scikit-learn extra-trees regressor."""
    return {
        "policy": Categorical(hp_name="policy", current_actual_value=EpsGreedy(epsilon=Parameter(value=0)),
                              obj_name="policy"),
        "approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor,
                                    obj_name="approximator"),
        "n_iterations": Integer(hp_name="n_iterations", current_actual_value=n_iterations, range_of_values=[1, 100],
                                obj_name="n_iterations"),
        "n_estimators": Integer(hp_name="n_estimators", current_actual_value=n_estimators, range_of_values=[2, 500],
                                obj_name="n_estimators"),
        "min_samples_split": Integer(hp_name="min_samples_split", current_actual_value=5, range_of_values=[2, 50],
                                     obj_name="min_samples_split"),
        "min_samples_leaf": Integer(hp_name="min_samples_leaf", current_actual_value=2, range_of_values=[1, 50],
                                    obj_name="min_samples_leaf"),
        "random_state": Integer(hp_name="random_state", current_actual_value=3, obj_name="random_state"),
    }


def build_pipeline(n_samples=50000, model_block=None, name="default_car_on_hill"):
    """The default pipeline, optionally with another last block."""
    metric = DiscountedReward(obj_name="discounted_reward", n_episodes=10, batch=True)
    generation = DataGenerationRandomUniformPolicy(
        eval_metric=metric, obj_name="random_data", n_jobs=2,
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples, obj_name="n_samples")})
    if model_block is None:
        model_block = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi",
                                                        algo_params=extra_trees_fqi_params())
    blocks = [generation, DataPreparationIdentity(eval_metric=metric, obj_name="identity_data"),
              FeatureEngineeringIdentity(eval_metric=metric, obj_name="identity_features"), model_block]
    return OfflineRLPipeline(list_of_block_objects=blocks, eval_metric=metric, obj_name=name)


env = BaseCarOnHill(obj_name="car_on_hill")
pipeline = build_pipeline()
train_data = None
