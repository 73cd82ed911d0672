"""Online DQN on MushroomRL's CartPole.

DQN with the reference's network (one hidden layer of 16 ReLU units) but a budget that fits a few
minutes on 2 cores: 1,000 steps of initial replay fill (counted in the learning curve), then 5
epochs of 2,000 steps with one fit per step, epsilon 0.1, lr 1e-2, target update every 100 steps.
Evaluated by DiscountedReward over 10 batch episodes after every epoch (``extras['dict_of_evals']``).

    python -m arlo_dag run pipelines/online_dqn_cartpole.py
"""

from mushroom_rl.utils.parameters import Parameter

from arlo_dag import DiscountedReward, OnlineRLPipeline
from stages import BaseCartPole, ModelGenerationMushroomOnlineDQN

metric = DiscountedReward(obj_name="discounted_reward", n_episodes=10, batch=True)
dqn = ModelGenerationMushroomOnlineDQN(eval_metric=metric, obj_name="dqn")
dqn.set_param_values(initial_replay_size=1000, n_episodes=None, n_episodes_per_fit=None, n_steps=2000,
                     n_steps_per_fit=1, n_epochs=5, lr=1e-2, epsilon=Parameter(0.1), target_update_frequency=100)

env = BaseCartPole(obj_name="cartpole", horizon=300)
pipeline = OnlineRLPipeline(list_of_block_objects=[dqn], eval_metric=metric, obj_name="online_dqn_cartpole")
train_data = None
