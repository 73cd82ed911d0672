"""Timings of the data blocks: FSCMI and RFS on 10k samples of a 10-dimensional problem, and MEPOL
seconds per epoch at ARLO's default sizes.

Usage::

    python benchmarks/bench_data_blocks.py [--samples 10000] [--mepol-epochs 2] [--skip-mepol]

Prints one line per measurement.  The 10-dimensional problem has 5 relevant state variables
(a chain feeding the reward) and 5 pure-noise ones, one action; it is drawn with a uniform random
policy.  MEPOL runs on the library's LQG with a 2-d state (A = B = I), 20 trajectories of 500 steps,
k = 30, a [300, 300] ReLU policy, up to 20 off-policy steps per epoch.
"""

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402


def synthetic_dataset(n, seed=0):
    from arlo_dag import Box, TabularDataSet

    rng = np.random.default_rng(seed)
    d = 10
    s = rng.uniform(-1, 1, (n, d))
    a = rng.uniform(-1, 1, (n, 1))
    r = s[:, 0] - s[:, 1] ** 2 + 0.2 * a[:, 0]
    ns = rng.uniform(-1, 1, (n, d))
    ns[:, 0] = 0.5 * s[:, 0] + 0.5 * s[:, 2]
    ns[:, 1] = 0.9 * s[:, 1] + 0.1 * a[:, 0]
    ns[:, 2] = 0.5 * s[:, 2] + 0.5 * s[:, 3]
    ns[:, 3] = 0.5 * s[:, 3] + 0.5 * s[:, 4]
    ns[:, 4] = 0.9 * s[:, 4] + 0.1 * rng.uniform(-1, 1, n)
    ns[:, :5] += 0.05 * rng.normal(size=(n, 5))
    last = np.zeros(n)
    last[9::10] = 1
    return TabularDataSet.from_arrays(s, a, r, ns, np.zeros(n), last, observation_space=Box(-np.ones(d), np.ones(d)),
                                      action_space=Box(-np.ones(1), np.ones(1)), discrete_actions=False,
                                      discrete_observations=False, gamma=0.9, horizon=10, obj_name="synthetic")


def bench_selection(n):
    from arlo_dag import SomeSpecificMetric
    from stages import FeatureEngineeringFSCMI, FeatureEngineeringRFS

    metric = SomeSpecificMetric(obj_name="none")
    data = synthetic_dataset(n)
    for cls in (FeatureEngineeringRFS, FeatureEngineeringFSCMI):
        block = cls(eval_metric=metric, obj_name=cls.__name__, verbosity=0)  # ARLO's defaults
        start = time.perf_counter()
        out = block.learn(train_data=data, store=False)
        seconds = time.perf_counter() - start
        print(f"{cls.__name__}: {seconds:.2f} s on {n} samples x 10 dims (defaults); "
              f"kept {out.extras['selected_state_features']}", flush=True)


def bench_mepol(epochs):
    import torch

    from arlo_dag import Integer, SomeSpecificMetric
    from stages import LQG, DataGenerationMEPOL
    from stages.data.mepol import run_mepol

    torch.set_num_threads(1)
    env = LQG(obj_name="lqg2", A=np.eye(2), B=np.eye(2), Q=np.eye(2), R=np.eye(2), env_noise=0.01 * np.eye(2),
              controller_noise=np.eye(2), horizon=500).to_spec()
    block = DataGenerationMEPOL(eval_metric=SomeSpecificMetric(obj_name="none"), obj_name="mepol", verbosity=0)
    params = block.get_params()
    params["num_epochs"] = Integer(hp_name="num_epochs", current_actual_value=epochs, obj_name="e")
    block.set_params(params)
    start = time.perf_counter()
    _, history = run_mepol(env, block.stage_params(), seed=0)
    total = time.perf_counter() - start
    print(f"MEPOL off-policy steps per epoch {history['off_iters']}, backtracks {history['backtracks']}",
          flush=True)
    print(f"MEPOL setup (zero-mean start 100 x 5000 + initial full entropy): {history['setup_seconds']:.2f} s; "
          f"whole run {total:.2f} s", flush=True)
    seconds = ", ".join(f"{x:.2f}" for x in history["epoch_seconds"])
    print(f"MEPOL: {np.mean(history['epoch_seconds']):.2f} s per epoch at default sizes (epochs: {seconds})",
          flush=True)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--samples", type=int, default=10000)
    parser.add_argument("--mepol-epochs", type=int, default=2)
    parser.add_argument("--skip-mepol", action="store_true")
    parser.add_argument("--skip-selection", action="store_true")
    args = parser.parse_args()
    if not args.skip_selection:
        bench_selection(args.samples)
    if not args.skip_mepol:
        bench_mepol(args.mepol_epochs)


if __name__ == "__main__":
    main()
