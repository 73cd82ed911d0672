"""Benchmarks of the online blocks; prints its figures.

    python benchmarks/bench_online.py speed            # seconds per 10k environment steps
    python benchmarks/bench_online.py lqg [--budget S]  # best return on ARLO's LQG experiment

``speed``: DQN and PPO on CartPole (Discrete), PPO, SAC and DDPG on InvertedPendulum (Box), at the
default network and batch sizes (16 ReLU units; batch 32 / 64 / 256 / 100), no evaluation during
learning (SomeSpecificMetric).  Replay-based agents: 1,000 steps of initial replay fill + 9,000
steps with one fit per step; PPO: 10,000 steps, one fit per 1,000 steps (10 policy epochs).

``lqg``: GPOMDP, PPO, SAC and DDPG on ARLO's LQG experiment (A = I2, B = [[1,0,0],[0,0,1]],
Q = 0.7 I2, R = 0.3 I3, max_pos = max_action = 3.5, env_noise = 0.1 I2, horizon 15, gamma 0.9),
each given about ``budget`` seconds (default 100, so the four fit in 7 minutes here): epochs are
added until the budget is spent.  Every epoch is evaluated by DiscountedReward over 100 batch
episodes (the same seeds throughout); the best epoch is reported beside the return of
``LQG.get_optimal_K()`` on the same 100 episodes.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import stages  # noqa: E402
from arlo_dag import BasePolicy, BlockOutput, DiscountedReward  # noqa: E402
from arlo_dag.engine.metric import SomeSpecificMetric  # noqa: E402


def speed():
    cartpole = stages.BaseCartPole(obj_name="cartpole", horizon=500, verbosity=0)
    pendulum = stages.BaseInvertedPendulum(obj_name="pendulum", horizon=500, verbosity=0)
    none = SomeSpecificMetric("none", verbosity=0)
    runs = [("DQN", stages.ModelGenerationMushroomOnlineDQN, cartpole, True),
            ("PPO (Discrete)", stages.ModelGenerationMushroomOnlinePPO, cartpole, False),
            ("PPO (Box)", stages.ModelGenerationMushroomOnlinePPO, pendulum, False),
            ("SAC", stages.ModelGenerationMushroomOnlineSAC, pendulum, True),
            ("DDPG", stages.ModelGenerationMushroomOnlineDDPG, pendulum, True)]
    print("| block | env | s / 10k steps |")
    print("|---|---|---|")
    for label, cls, env, replay in runs:
        block = cls(none, "b", verbosity=0)
        if replay:
            block.set_param_values(initial_replay_size=1000, n_episodes=None, n_episodes_per_fit=None, n_steps=9000,
                                   n_steps_per_fit=1, n_epochs=1)
        else:
            block.set_param_values(n_episodes=None, n_episodes_per_fit=None, n_steps=10000, n_steps_per_fit=1000,
                                   n_epochs=1)
        start = time.perf_counter()
        out = block.learn(env=env, store=False)
        seconds = time.perf_counter() - start
        assert out.extras["n_steps_total"] == 10000
        print(f"| {label} | {type(env).__name__} | {seconds:.1f} |", flush=True)


def arlo_lqg():
    return stages.LQG(obj_name="lqg", A=np.eye(2), B=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
                      Q=0.7 * np.eye(2), R=0.3 * np.eye(3), max_pos=3.5, max_action=3.5, env_noise=0.1 * np.eye(2),
                      controller_noise=0.1 * np.eye(3), horizon=15, gamma=0.9, verbosity=0)


class _Linear:
    """``a = K s`` behind predict() (the optimal-gain baseline)."""

    def __init__(self, K):
        self.K = np.asarray(K)

    def predict(self, x):
        x = np.asarray(x, dtype=float)
        return x @ self.K.T if x.ndim > 1 else self.K @ x


def lqg(budget):
    env = arlo_lqg()
    metric = DiscountedReward("dr", n_episodes=100, batch=True, verbosity=0)
    K = env.get_optimal_K()
    lin = _Linear(K)
    from mushroom_rl.policy import DeterministicPolicy

    optimal = metric.evaluate(BlockOutput("opt", env=env, policy=BasePolicy(DeterministicPolicy(lin),
                                                                              "generic_regressor", lin)))
    print(f"optimal K return (100 episodes): {optimal:.3f}")
    configs = [
        ("GPOMDP", stages.ModelGenerationMushroomOnlineGPOMDP,
         dict(n_episodes=100, n_episodes_per_fit=10, n_epochs=1), 0),
        ("PPO", stages.ModelGenerationMushroomOnlinePPO,
         dict(n_episodes=None, n_episodes_per_fit=None, n_steps=3000, n_steps_per_fit=300, n_epochs=1,
              actor_lr=3e-3, critic_lr=3e-3), 0),
        ("SAC", stages.ModelGenerationMushroomOnlineSAC,
         dict(initial_replay_size=500, batch_size=64, n_episodes=None, n_episodes_per_fit=None, n_steps=1500,
              n_steps_per_fit=1, n_epochs=1, actor_lr=1e-3, critic_lr=1e-3), 500),
        ("DDPG", stages.ModelGenerationMushroomOnlineDDPG,
         dict(initial_replay_size=500, batch_size=64, n_episodes=None, n_episodes_per_fit=None, n_steps=1500,
              n_steps_per_fit=1, n_epochs=1), 500),
    ]
    print("| block | epochs | env steps | wall s | untrained | best epoch | last epoch | optimal K |")
    print("|---|---|---|---|---|---|---|---|")
    for label, cls, kw, _ in configs:
        # time one epoch, then run the number of epochs that fits the budget (one learn, one curve)
        probe = cls(metric, label.lower(), verbosity=0)
        probe.set_param_values(**kw)
        start = time.perf_counter()
        probe.learn(env=env, store=False)
        one = time.perf_counter() - start
        n_epochs = max(1, int((budget - one) / max(one, 1e-3)))
        block = cls(metric, label.lower(), verbosity=0)
        block.set_param_values(**{**kw, "n_epochs": n_epochs})
        start = time.perf_counter()
        block.learn(env=env, store=False)
        wall = one + time.perf_counter() - start
        curve = {s: float(np.mean(v)) for s, v in sorted(block.dict_of_evals.items())}
        values = list(curve.values())
        print(f"| {label} | {n_epochs} | {max(curve)} | {wall:.0f} | {values[0]:.3f} | {max(values):.3f} | "
              f"{values[-1]:.3f} | {optimal:.3f} |", flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("what", choices=["speed", "lqg"])
    parser.add_argument("--budget", type=float, default=100.0)
    args = parser.parse_args()
    speed() if args.what == "speed" else lqg(args.budget)
