"""Evidence the online blocks learn: each run, with fixed seeds and a small budget, ends better than
the same block's untrained policy evaluated by the same metric on the same episode seeds
(``dict_of_evals[0]``, recorded before any learning)."""

import numpy as np
import pytest
from mushroom_rl.utils.parameters import Parameter

import stages
from arlo_dag import DiscountedReward


def small_lqg():
    """1-d LQG where doing nothing is clearly worse than the optimal gain."""
    return stages.LQG("lqg", R=0.1 * np.eye(1), max_pos=3.0, max_action=3.0, env_noise=0.01 * np.eye(1),
                      horizon=20, gamma=0.9, verbosity=0)


def cartpole():
    return stages.BaseCartPole("cartpole", horizon=100, verbosity=0)


def metric(n=10):
    return DiscountedReward("dr", n_episodes=n, batch=True, verbosity=0)


def curve(block):
    steps = sorted(block.dict_of_evals)
    return steps, [float(np.mean(block.dict_of_evals[s])) for s in steps]


@pytest.mark.slow
def test_dqn_learns_cartpole():
    block = stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn", verbosity=0)
    block.set_param_values(initial_replay_size=500, n_episodes=None, n_episodes_per_fit=None, n_steps=1500,
                           n_steps_per_fit=1, n_epochs=2, lr=1e-2, epsilon=Parameter(0.1),
                           target_update_frequency=100)
    out = block.learn(env=cartpole(), store=False)
    steps, means = curve(block)
    assert steps == [0, 500, 2000, 3500]  # the initial replay fill counts in the steps
    assert out.extras["n_steps_total"] == 3500
    assert means[-1] > means[0] + 0.2
    assert out.policy_eval["eval_mean"] == pytest.approx(means[-1])


@pytest.mark.slow
def test_ppo_learns_discrete_cartpole():
    block = stages.ModelGenerationMushroomOnlinePPO(metric(), "ppo", verbosity=0)
    block.set_param_values(n_episodes=None, n_episodes_per_fit=None, n_steps=1000, n_steps_per_fit=200, n_epochs=3,
                           actor_lr=3e-3, critic_lr=3e-3, beta=1.0)
    block.learn(env=cartpole(), store=False)
    _, means = curve(block)
    assert means[-1] > means[0] + 0.2


@pytest.mark.slow
def test_ppo_learns_continuous_lqg():
    block = stages.ModelGenerationMushroomOnlinePPO(metric(20), "ppo", verbosity=0)
    block.set_param_values(n_episodes=None, n_episodes_per_fit=None, n_steps=400, n_steps_per_fit=100, n_epochs=3)
    block.learn(env=small_lqg(), store=False)
    _, means = curve(block)
    assert means[-1] > means[0] + 0.1 * abs(means[0])


@pytest.mark.slow
@pytest.mark.parametrize("cls", [stages.ModelGenerationMushroomOnlineSAC, stages.ModelGenerationMushroomOnlineDDPG])
def test_sac_and_ddpg_learn_small_lqg(cls):
    # seeder 3: with seeder 2 DDPG's untrained actor happens to be near the optimal gain already
    block = cls(metric(20), "ac", seeder=3, verbosity=0)
    block.set_param_values(initial_replay_size=200, batch_size=64, n_episodes=None, n_episodes_per_fit=None,
                           n_steps=300, n_steps_per_fit=1, n_epochs=2)
    block.learn(env=small_lqg(), store=False)
    steps, means = curve(block)
    assert steps[:2] == [0, 200]
    assert means[-1] > means[0] + 0.1 * abs(means[0])


@pytest.mark.slow
def test_gpomdp_learns_1d_lqg():
    env = small_lqg()
    block = stages.ModelGenerationMushroomOnlineGPOMDP(metric(20), "gpomdp", verbosity=0)
    block.set_param_values(n_episodes=20, n_episodes_per_fit=10, n_epochs=3)
    out = block.learn(env=env, store=False)
    _, means = curve(block)
    assert means[-1] > means[0] + 0.1 * abs(means[0])
    # the learnt linear gain moves from 0 towards the optimal (negative) gain
    gain = float(np.ravel(out.policy.approximator.get_weights())[0])
    assert gain < 0 and np.sign(gain) == np.sign(float(env.get_optimal_K()[0, 0]))
