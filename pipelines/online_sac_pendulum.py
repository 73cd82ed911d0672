"""Online SAC on MushroomRL's InvertedPendulum (§14.5, §20.9): swing-up and balance, reward cos(angle).

SAC with the reference's networks (one hidden layer of 16 ReLU units) and a budget that fits a few
minutes on 2 cores: 500 steps of initial replay fill, then 5 epochs of 1,500 steps with one fit per
step (batch 64).  Evaluated by DiscountedReward over 5 batch episodes of 300 steps after each epoch.

    python -m arlo_dag run pipelines/online_sac_pendulum.py
"""

from arlo_dag import DiscountedReward, OnlineRLPipeline
from stages import BaseInvertedPendulum, ModelGenerationMushroomOnlineSAC

metric = DiscountedReward(obj_name="discounted_reward", n_episodes=5, batch=True)
sac = ModelGenerationMushroomOnlineSAC(eval_metric=metric, obj_name="sac")
sac.set_param_values(initial_replay_size=500, batch_size=64, n_episodes=None, n_episodes_per_fit=None,
                     n_steps=1500, n_steps_per_fit=1, n_epochs=5, actor_lr=1e-3, critic_lr=1e-3)

env = BaseInvertedPendulum(obj_name="inverted_pendulum", horizon=300, gamma=0.99)
pipeline = OnlineRLPipeline(list_of_block_objects=[sac], eval_metric=metric, obj_name="online_sac_pendulum")
train_data = None
