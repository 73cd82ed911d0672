"""Online SAC on MushroomRL's InvertedPendulum: swing-up from the horizontal, reward cos(angle).

The environment keeps the reference's physics (m=1, l=1, g=9.8, mu=1e-2, max_u=5, dt=0.01, start at
pi/2, gamma=0.99) with a 300-step (3 s) horizon for the example.  Settings that make SAC learn in a
few minutes on 2 cores (the block's other defaults are the reference's):

- ``n_features`` 64 (the reference's 16 units learn too little in this budget), ``actor_lr`` and
  ``critic_lr`` 1e-3, ``batch_size`` 256, ``tau`` 0.005, ``warmup_transitions`` 100;
- ``lr_alpha`` 3e-3: the entropy coefficient starts at 1, which outweighs this task's per-step
  reward (in [-1, 1]); at the default 3e-4 it decays too slowly and the policy stays close to random
  (the earlier settings' curve went from -13.9 down to -43);
- 1,000 steps of initial replay fill, then 8 epochs of 2,000 steps with one fit per step (17,000
  environment steps in all); DiscountedReward over 5 batch episodes after each epoch (the start is
  fixed, so the 5 episodes are identical: the evaluation is exact).

Measured (2-core machine shared with other jobs, this command, cold cache): 105 s wall (the SAC
stage 100 s); the untrained policy's discounted return (``extras['dict_of_evals'][0]``) -39.37, the
final one (printed DiscountedReward, the last entry) -10.63, i.e. +28.7.  The curve by steps:
0: -39.4, 1000: -39.4, 3000: -52.7, 5000: -50.9, 7000: -40.8, 9000: -31.4, 11000: -26.8,
13000: -20.4, 15000: -11.2, 17000: -10.6 (a run to 25,000 steps stayed near -11: a plateau).
A hand-written energy-pumping swing-up controller reaches about +9.5 on the same episode, so the
learnt policy improves clearly but has not learnt the full swing-up in this budget.

    python -m arlo_dag run pipelines/online_sac_pendulum.py --cache-dir /tmp/sac_cache --no-progress
"""

from arlo_dag import DiscountedReward, OnlineRLPipeline
from stages import BaseInvertedPendulum, ModelGenerationMushroomOnlineSAC

metric = DiscountedReward(obj_name="discounted_reward", n_episodes=5, batch=True)
sac = ModelGenerationMushroomOnlineSAC(eval_metric=metric, obj_name="sac")
sac.set_param_values(initial_replay_size=1000, batch_size=256, n_episodes=None, n_episodes_per_fit=None,
                     n_steps=2000, n_steps_per_fit=1, n_epochs=8, n_features=64, actor_lr=1e-3, critic_lr=1e-3,
                     lr_alpha=3e-3, tau=0.005, warmup_transitions=100)

env = BaseInvertedPendulum(obj_name="inverted_pendulum", horizon=300, gamma=0.99)
pipeline = OnlineRLPipeline(list_of_block_objects=[sac], eval_metric=metric, obj_name="online_sac_pendulum")
train_data = None
