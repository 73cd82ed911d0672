"""Helpers of tests/test_continuation.py shared with the subprocess it kills (same module name in both,
so the stage keys agree): a tiny CarOnHill FQI / DoubleFQI pipeline and a regressor that can be slowed
down from the environment (``$ARLO_TEST_FIT_SLEEP`` seconds per fit; the result does not change)."""

import os
import time

from sklearn.ensemble import ExtraTreesRegressor

__all__ = ["SlowExtraTrees", "fqi_pipeline", "car", "main"]


class SlowExtraTrees(ExtraTreesRegressor):
    """ExtraTreesRegressor that sleeps ``$ARLO_TEST_FIT_SLEEP`` seconds before each fit."""

    def fit(self, X, y, sample_weight=None):
        time.sleep(float(os.environ.get("ARLO_TEST_FIT_SLEEP", "0")))
        return super().fit(X, y, sample_weight=sample_weight)


def car():
    from stages import BaseCarOnHill

    return BaseCarOnHill(obj_name="car", verbosity=0)


def fqi_pipeline(n_iterations, double=False, n_estimators=4, random_state=0, approximator=None, n_samples=200,
                 it_range=(1, 60), regressor_type="action_regressor"):
    """CarOnHill random data -> FQI (or DoubleFQI) -> batch DiscountedReward (3 episodes)."""
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter

    from arlo_dag import Categorical, DiscountedReward, Integer, OfflineRLPipeline
    from stages import (
        DataGenerationRandomUniformPolicy,
        ModelGenerationMushroomOfflineDoubleFQI,
        ModelGenerationMushroomOfflineFQI,
    )

    metric = DiscountedReward(obj_name="dr", n_episodes=3, batch=True, verbosity=0)
    gen = DataGenerationRandomUniformPolicy(
        eval_metric=metric, obj_name="gen", verbosity=0,
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples, obj_name="ns")})
    params = {
        "policy": Categorical(hp_name="policy", current_actual_value=EpsGreedy(epsilon=Parameter(value=0)),
                              obj_name="p"),
        "approximator": Categorical(hp_name="approximator", current_actual_value=approximator or ExtraTreesRegressor,
                                    obj_name="a"),
        "n_iterations": Integer(hp_name="n_iterations", current_actual_value=n_iterations,
                                range_of_values=list(it_range), obj_name="it", to_mutate=True),
        "n_estimators": Integer(hp_name="n_estimators", current_actual_value=n_estimators, range_of_values=[2, 50],
                                obj_name="ne"),
        "random_state": Categorical(hp_name="random_state", current_actual_value=random_state, obj_name="rs"),
    }
    cls = ModelGenerationMushroomOfflineDoubleFQI if double else ModelGenerationMushroomOfflineFQI
    fqi = cls(eval_metric=metric, obj_name="fqi", algo_params=params, verbosity=0, regressor_type=regressor_type)
    return OfflineRLPipeline(list_of_block_objects=[gen, fqi], eval_metric=metric, obj_name="cont", verbosity=0)


def main(store_root, n_iterations):
    """Learn the slow-regressor FQI pipeline with ``n_iterations`` on ``store_root`` (the killed run)."""
    from arlo_dag import Store

    fqi_pipeline(int(n_iterations), approximator=SlowExtraTrees).learn(env=car(), store=Store(store_root),
                                                                       progress=False)



def lspi_pipeline(max_iterations, epsilon=1e-9):
    """CarOnHill random data -> LSPI (Gaussian RBF features, 3 per dimension) -> batch DiscountedReward."""
    from arlo_dag import DiscountedReward, Integer, OfflineRLPipeline, Real
    from stages import DataGenerationRandomUniformPolicy, ModelGenerationMushroomOfflineLSPI

    metric = DiscountedReward(obj_name="dr", n_episodes=3, batch=True, verbosity=0)
    gen = DataGenerationRandomUniformPolicy(
        eval_metric=metric, obj_name="gen", verbosity=0,
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=200, obj_name="ns")})
    lspi = ModelGenerationMushroomOfflineLSPI(eval_metric=metric, obj_name="lspi", verbosity=0, algo_params={
        "max_iterations": Integer(hp_name="max_iterations", current_actual_value=max_iterations, obj_name="mi"),
        "epsilon": Real(hp_name="epsilon", current_actual_value=epsilon, obj_name="eps"),
        "n_basis_per_dim": Integer(hp_name="n_basis_per_dim", current_actual_value=3, obj_name="nb")})
    return OfflineRLPipeline(list_of_block_objects=[gen, lspi], eval_metric=metric, obj_name="cont_lspi", verbosity=0)
