"""Random steps per second through BaseHopper vs raw gymnasium Hopper-v5.

Usage:  python benchmarks/bench_environments.py [--steps 10000] [--rounds 10]

Every variant steps the same pre-drawn uniform random actions (so only the environment's cost is
timed) and resets when the episode terminates or reaches 1000 steps.  Variants:

- gymnasium Hopper-v5 via ``gym.make`` (TimeLimit, OrderEnforcing and PassiveEnvChecker wrappers);
- gymnasium ``HopperEnv()`` unwrapped (the bare simulator: what BaseHopper wraps);
- BaseHopper (``step`` returns ``(obs, reward, absorbing, info)``, counts steps to the horizon).

Also timed: drawing the action inside the loop (``action_space.sample()`` vs
``sample_from_box_action_space()``).  Rounds are interleaved and the median is reported; the
overhead is BaseHopper against the unwrapped HopperEnv.
"""

import argparse
import os
import platform
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv  # noqa: E402

from stages import BaseHopper  # noqa: E402

HORIZON = 1000


def run_gym(env, actions, sample=False):
    env.reset(seed=0)
    t, start = 0, time.perf_counter()
    for a in actions:
        if sample:
            a = env.action_space.sample()
        _, _, terminated, truncated, _ = env.step(a)
        t += 1
        if terminated or truncated or t >= HORIZON:
            env.reset()
            t = 0
    return len(actions) / (time.perf_counter() - start)


def run_ours(env, actions, sample=False):
    env.seed(0)
    env.reset()
    t, start = 0, time.perf_counter()
    for a in actions:
        if sample:
            a = env.sample_from_box_action_space()
        _, _, absorbing, _ = env.step(a)
        t += 1
        if absorbing or t >= env.horizon:
            env.reset()
            t = 0
    return len(actions) / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=10000)
    parser.add_argument("--rounds", type=int, default=10)
    args = parser.parse_args()
    actions = np.random.default_rng(0).uniform(-1, 1, size=(args.steps, 3))
    variants = {
        "gymnasium gym.make('Hopper-v5')": (lambda: gym.make("Hopper-v5"), run_gym, False),
        "gymnasium HopperEnv() unwrapped": (HopperEnv, run_gym, False),
        "arlo_dag BaseHopper": (lambda: BaseHopper(obj_name="hopper", verbosity=0), run_ours, False),
        "gymnasium HopperEnv(), action_space.sample()": (HopperEnv, run_gym, True),
        "arlo_dag BaseHopper, sample_from_box_action_space()": (
            lambda: BaseHopper(obj_name="hopper", verbosity=0), run_ours, True),
    }
    envs = {name: make() for name, (make, _, _) in variants.items()}
    results = {name: [] for name in variants}
    for name, (_, runner, sample) in variants.items():  # warm-up
        runner(envs[name], actions[:1000], sample)
    for _ in range(args.rounds):
        for name, (_, runner, sample) in variants.items():
            results[name].append(runner(envs[name], actions, sample))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, gymnasium {gym.__version__}")
    print(f"{args.steps} steps x {args.rounds} rounds, median steps/s (min-max)")
    for name, values in results.items():
        print(f"  {name:55s} {statistics.median(values):9.0f}  ({min(values):.0f}-{max(values):.0f})")
    best = {name: max(values) for name, values in results.items()}
    raw = statistics.median(results["gymnasium HopperEnv() unwrapped"])
    ours = statistics.median(results["arlo_dag BaseHopper"])
    made = statistics.median(results["gymnasium gym.make('Hopper-v5')"])
    print(f"BaseHopper overhead vs unwrapped HopperEnv: {100 * (raw / ours - 1):+.1f} % time per step")
    print(f"BaseHopper overhead vs gym.make('Hopper-v5'): {100 * (made / ours - 1):+.1f} % time per step")
    s_raw = statistics.median(results["gymnasium HopperEnv(), action_space.sample()"])
    s_ours = statistics.median(results["arlo_dag BaseHopper, sample_from_box_action_space()"])
    print(f"with the action drawn in the loop: {100 * (s_raw / s_ours - 1):+.1f} % time per step")
    print(f"best rounds (least disturbed by other load): BaseHopper vs unwrapped HopperEnv "
          f"{100 * (best['gymnasium HopperEnv() unwrapped'] / best['arlo_dag BaseHopper'] - 1):+.1f} %")
    # the wrapper's own cost per step, timed directly: BaseHopper.step minus the gymnasium step it calls
    env = envs["arlo_dag BaseHopper"]
    env.reset()
    n = min(len(actions), 5000)
    inner, outer = [], []
    for _ in range(args.rounds):
        env.seed(0)
        start = time.perf_counter()
        for a in actions[:n]:
            env.mujoco_env.step(a)
        inner.append((time.perf_counter() - start) / n)
        env.seed(0)
        start = time.perf_counter()
        for a in actions[:n]:
            env.step(a)
        outer.append((time.perf_counter() - start) / n)
    print(f"per step, same env, no resets: gymnasium step {1e6 * min(inner):.1f} us, BaseHopper.step "
          f"{1e6 * min(outer):.1f} us (best of {args.rounds}), difference {1e6 * (min(outer) - min(inner)):+.2f} us")


if __name__ == "__main__":
    main()
