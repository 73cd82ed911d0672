"""Shared fixtures: tiny problems that run in a fraction of a second."""

import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture
def store(tmp_path):
    from arlo_dag import Store

    return Store(str(tmp_path / "cache"))


def make_small_offline_pipeline(n_samples=300, n_estimators=5, n_iterations=3, n_episodes=3, name="pipe"):
    """CarOnHill → random data → identities → FQI (small extra-trees) → DiscountedReward."""

    from arlo_dag import DiscountedReward, Integer, OfflineRLPipeline
    from stages import (
        DataGenerationRandomUniformPolicy,
        DataPreparationIdentity,
        FeatureEngineeringIdentity,
        ModelGenerationMushroomOfflineFQI,
    )

    metric = DiscountedReward(obj_name="dr", n_episodes=n_episodes, batch=True)
    gen = DataGenerationRandomUniformPolicy(
        eval_metric=metric, obj_name="gen",
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples, obj_name="ns")})
    fqi = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi", algo_params=small_fqi_params(
        n_estimators=n_estimators, n_iterations=n_iterations))
    blocks = [gen, DataPreparationIdentity(eval_metric=metric, obj_name="prep"),
              FeatureEngineeringIdentity(eval_metric=metric, obj_name="fe"), fqi]
    return OfflineRLPipeline(list_of_block_objects=blocks, eval_metric=metric, obj_name=name)


def small_fqi_params(n_estimators=5, n_iterations=3, random_state=0):
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter
    from sklearn.ensemble import ExtraTreesRegressor

    from arlo_dag import Categorical, Integer

    return {
        "policy": Categorical(hp_name="policy", current_actual_value=EpsGreedy(epsilon=Parameter(value=0)), obj_name="p"),
        "approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor, obj_name="a"),
        "n_iterations": Integer(hp_name="n_iterations", current_actual_value=n_iterations, range_of_values=[1, 50],
                                obj_name="it", to_mutate=True),
        "n_estimators": Integer(hp_name="n_estimators", current_actual_value=n_estimators, range_of_values=[2, 50],
                                obj_name="ne", to_mutate=True),
        "random_state": Integer(hp_name="random_state", current_actual_value=random_state, obj_name="rs"),
    }


@pytest.fixture
def small_pipeline():
    return make_small_offline_pipeline


@pytest.fixture
def car_on_hill():
    from stages import BaseCarOnHill

    return BaseCarOnHill(obj_name="car_on_hill", verbosity=0)


@pytest.fixture(scope="module")
def car_data():
    """200 CarOnHill transitions from the tunable offline pipeline's random data generation (once per module)."""
    from arlo_dag import SerialExecutor
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

    gen = tunable_offline_pipeline(car_on_hill_metric(2), n_samples=200).list_of_block_objects[0]
    return gen.learn(env=car_on_hill_env(), store=False, executor=SerialExecutor(progress=False)).train_data
