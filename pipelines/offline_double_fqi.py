"""Offline example: CarOnHill → 3000 random transitions → DoubleFQI (extra trees) → DiscountedReward.

Run it with ``python pipelines/offline_double_fqi.py`` (about half a minute on 2 cores), or load
it as a pipeline file: it defines ``pipeline`` (an OfflineRLPipeline), ``env`` and ``train_data``
(None: the DataGeneration block draws the data from ``env``).

The data is drawn from episodes that start anywhere on the hill (so random actions see the goal);
the evaluation, as every DiscountedReward, starts from the environment's reset().
"""

import numpy as np
from sklearn.ensemble import ExtraTreesRegressor

from arlo_dag import Categorical, DiscountedReward, Integer, OfflineRLPipeline
from stages import BaseCarOnHill, DataGenerationRandomUniformPolicy, ModelGenerationMushroomOfflineDoubleFQI


class CarOnHillRandomStart(BaseCarOnHill):
    """CarOnHill whose episodes start at a uniform random position and velocity."""

    def reset(self, state=None):
        if state is None:
            state = np.array([self.local_prng.uniform(-1, 1), self.local_prng.uniform(-3, 3)])
        return BaseCarOnHill.reset(self, state)


def _hp(cls, name, value, **kw):
    return cls(hp_name=name, current_actual_value=value, obj_name=f"{name}_double_fqi", **kw)


env = CarOnHillRandomStart(obj_name="car_on_hill", verbosity=0)
metric = DiscountedReward(obj_name="discounted_reward", n_episodes=50, batch=True, verbosity=0)
data_gen = DataGenerationRandomUniformPolicy(
    eval_metric=metric, obj_name="random_data", verbosity=0,
    algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=3000, range_of_values=[100, 100000],
                                      obj_name="n_samples_random_data")})
_defaults = ModelGenerationMushroomOfflineDoubleFQI(eval_metric=metric, obj_name="tmp", verbosity=0).get_params()
double_fqi = ModelGenerationMushroomOfflineDoubleFQI(
    eval_metric=metric, obj_name="double_fqi", verbosity=0,
    algo_params={"policy": _defaults["policy"],
                 "approximator": _hp(Categorical, "approximator", ExtraTreesRegressor),
                 "n_iterations": _hp(Integer, "n_iterations", 20, range_of_values=[1, 100]),
                 "n_estimators": _hp(Integer, "n_estimators", 20, range_of_values=[2, 200]),
                 "min_samples_leaf": _hp(Integer, "min_samples_leaf", 2, range_of_values=[1, 20]),
                 "random_state": _hp(Integer, "random_state", 0)})
pipeline = OfflineRLPipeline([data_gen, double_fqi], eval_metric=metric, obj_name="offline_double_fqi", verbosity=0)
train_data = None

if __name__ == "__main__":
    out = pipeline.learn(env=env, train_data=train_data)
    print(f"DoubleFQI on CarOnHill: mean discounted return {out.policy_eval['eval_mean']:.3f} "
          f"(variance {out.policy_eval['eval_var']:.3f}) over {metric.n_episodes} episodes")
    for record in pipeline.last_run.records:
        print(f"  {record.label}: {record.status} in {record.seconds:.2f} s")
