"""Batch vs non-batch DiscountedReward on 100 LQG episodes.

Usage: python benchmarks/bench_metrics.py [--episodes 100] [--repeats 3]

The environment is ARLO's LQG experiment (as the ARLO reference defines it: A = I2, B = [[1,0,0],[0,0,1]], Q = 0.7 I2,
R = 0.3 I3, max_pos = max_action = 3.5, env_noise = 0.1 I2, horizon 15, gamma 0.9).  The policies
are deterministic and approximator-based, so both modes return the same episodes (checked):

- ``lqg_gain``: LQG.get_optimal_K() wrapped as an approximator (``predict`` = one matmul);
- ``linear_regression``: a scikit-learn LinearRegression fitted to that gain;
- ``torch_mlp``: a 6-16-3 ReLU network (torch, one thread) behind ``predict``;
- ``extra_trees``: a scikit-learn ExtraTreesRegressor (10 trees) fitted to that gain.

Prints seconds per evaluation (best of ``--repeats``) and the speed-up of batch mode.
"""

import argparse
import time

import numpy as np


def make_env():
    from stages import LQG

    return LQG(obj_name="lqg_bench", A=np.eye(2), B=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), Q=0.7 * np.eye(2),
               R=0.3 * np.eye(3), max_pos=3.5, max_action=3.5, env_noise=0.1 * np.eye(2),
               controller_noise=np.eye(3), horizon=15, gamma=0.9, verbosity=0)


class Gain:
    def __init__(self, K):
        self.K = np.asarray(K)

    def predict(self, states):
        return np.atleast_2d(states) @ self.K.T


class TorchMLP:
    def __init__(self, seed=0):
        import torch

        torch.manual_seed(seed)
        self.net = torch.nn.Sequential(torch.nn.Linear(2, 16), torch.nn.ReLU(), torch.nn.Linear(16, 3))

    def predict(self, states):
        import torch

        with torch.no_grad():
            return self.net(torch.as_tensor(np.atleast_2d(states), dtype=torch.float32)).numpy()


def approximators(K):
    from sklearn.ensemble import ExtraTreesRegressor
    from sklearn.linear_model import LinearRegression

    rng = np.random.default_rng(0)
    x = rng.uniform(-3.5, 3.5, size=(2000, 2))
    y = x @ K.T
    return {"lqg_gain": Gain(K), "linear_regression": LinearRegression().fit(x, y), "torch_mlp": TorchMLP(),
            "extra_trees": ExtraTreesRegressor(n_estimators=10, random_state=0).fit(x, y)}


def main():
    import torch

    from arlo_dag import BasePolicy, BlockOutput, DiscountedReward

    torch.set_num_threads(1)
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    env = make_env()
    spec = env.to_spec()
    K = env.get_optimal_K()
    print(f"DiscountedReward on {args.episodes} LQG episodes (horizon 15), best of {args.repeats}")
    print(f"{'approximator':<18} {'non-batch s':>12} {'batch s':>9} {'speed-up':>9}  mean return")
    for name, approx in approximators(K).items():
        policy = BasePolicy(policy=_Draw(approx), regressor_type="generic_regressor", approximator=approx)
        out = BlockOutput(f"{name}_out", policy=policy)
        times, means = {}, {}
        for batch in (False, True):
            best = np.inf
            for _ in range(args.repeats):
                metric = DiscountedReward(obj_name="bench", n_episodes=args.episodes, batch=batch, verbosity=0)
                t = time.perf_counter()
                means[batch] = metric.evaluate(out, env=spec)
                best = min(best, time.perf_counter() - t)
            times[batch] = best
        assert np.isclose(means[False], means[True]), (name, means)
        print(f"{name:<18} {times[False]:>12.4f} {times[True]:>9.4f} {times[False] / times[True]:>8.1f}x  "
              f"{means[True]:.3f}")


class _Draw:
    """draw_action(state) of an approximator, one state at a time (what non-batch mode calls)."""

    def __init__(self, approx):
        self.approx = approx

    def draw_action(self, state):
        return np.asarray(self.approx.predict(np.atleast_2d(state))).reshape(-1)


if __name__ == "__main__":
    main()
