"""Online GPOMDP on ARLO's LQG experiment.

A = I2, B = [[1, 0, 0], [0, 0, 1]], Q = 0.7 I2, R = 0.3 I3, max_pos = max_action = 3.5,
env_noise = 0.1 I2, horizon 15, gamma 0.9.  GPOMDP with the reference's linear Gaussian policy
(state-dependent standard deviation) and AdaptiveOptimizer(eps=1e-2): 10 epochs of 100 episodes,
one fit per 10 episodes.  ``stages.LQG.get_optimal_K()`` gives the optimal gain to compare with.

    python -m arlo_dag run pipelines/online_gpomdp_lqg.py
"""

import numpy as np

from arlo_dag import DiscountedReward, OnlineRLPipeline
from stages import LQG, ModelGenerationMushroomOnlineGPOMDP


def arlo_lqg(obj_name="lqg"):
    """The LQG of ARLO's experiment."""
    return LQG(obj_name=obj_name, A=np.eye(2), B=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), Q=0.7 * np.eye(2),
               R=0.3 * np.eye(3), max_pos=3.5, max_action=3.5, env_noise=0.1 * np.eye(2),
               controller_noise=0.1 * np.eye(3), horizon=15, gamma=0.9)


metric = DiscountedReward(obj_name="discounted_reward", n_episodes=50, batch=True)
gpomdp = ModelGenerationMushroomOnlineGPOMDP(eval_metric=metric, obj_name="gpomdp")
gpomdp.set_param_values(n_episodes=100, n_episodes_per_fit=10, n_epochs=10)

env = arlo_lqg()
pipeline = OnlineRLPipeline(list_of_block_objects=[gpomdp], eval_metric=metric, obj_name="online_gpomdp_lqg")
train_data = None
