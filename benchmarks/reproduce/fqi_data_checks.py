"""Diagnostic for reproduction (a), FQI on CarOnHill: is our data block's CarOnHill data MushroomRL's, in law?

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/reproduce/fqi_data_checks.py --seeds 4

1. Replay: the actions of our data block's first 5,000 samples (seed 0) are replayed through
   MushroomRL's own ``CarOnHill`` with ``Core``'s episode rules (reset to (-0.5, 0), ``last`` at
   absorbing or at step ``horizon``); every state, next state, reward, absorbing and last flag must
   be equal (the largest difference is printed; an assertion fails on any reward/flag mismatch).
2. Statistics per seed of MushroomRL's 1,000 ``EpsGreedy(1)`` episodes (``Core.evaluate``, numpy
   seeded with the seed) and of our block's 55,000 samples (``generate_samples`` with the seed
   the block derives from its seeder): samples, episodes, episode length (mean, sd), share of
   action 1, share of action 1 at the first step of an episode, lag-1 autocorrelation of the
   actions, mean run length of equal actions, successes (+1), failures (-1), share of states
   with position > 0.5.  Each takes a few seconds (no fit).
"""

import argparse
import os
import sys

import numpy as np
from mushroom_rl.core import Core
from mushroom_rl.environments import CarOnHill
from mushroom_rl.utils.dataset import parse_dataset

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from fqi_plain_mushroom import make_agent, seed_everything  # noqa: E402

from arlo_dag.core.seeding import spawn_seeds  # noqa: E402
from stages import BaseCarOnHill  # noqa: E402
from stages.data.generation import generate_samples  # noqa: E402


def replay(n=5000, seed=0):
    """Replay our samples' actions through MushroomRL's CarOnHill; returns (largest state difference,
    number of mismatching starting states)."""
    s, a, r, ns, ab, last = generate_samples(BaseCarOnHill(obj_name="c", verbosity=0), n, spawn_seeds(seed, 1)[0])
    mdp = CarOnHill()
    state, steps, largest, bad = mdp.reset(), 0, 0.0, 0
    for i in range(n):
        bad += int(np.abs(state - s[i]).max() > 0)
        nxt, reward, absorbing, _ = mdp.step(a[i])
        steps += 1
        largest = max(largest, float(np.abs(nxt - ns[i]).max()))
        assert reward == r[i] and absorbing == bool(ab[i]), f"reward/absorbing differ at sample {i}"
        end = absorbing or steps >= mdp.info.horizon
        assert i == n - 1 or end == bool(last[i]), f"last differs at sample {i}"
        state, steps = (mdp.reset(), 0) if end else (nxt, steps)
    return largest, bad


def describe(s, a, r, last):
    ends = np.flatnonzero(last)
    lengths = np.diff(np.r_[-1, ends])
    a = a.ravel().astype(int)
    starts = np.r_[0, ends[:-1] + 1]
    runs = np.diff(np.flatnonzero(np.diff(np.r_[-1, a, -1]) != 0))
    return (f"n={len(r)} episodes={len(ends)} length {lengths.mean():.2f} (sd {lengths.std():.2f}) "
            f"a=1 {a.mean():.4f} first a=1 {a[starts].mean():.3f} lag-1 corr {np.corrcoef(a[:-1], a[1:])[0, 1]:+.4f} "
            f"run {runs.mean():.3f} +1 {(r == 1).sum()} -1 {(r == -1).sum()} p>0.5 {(s[:, 0] > 0.5).mean():.4f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args()
    largest, bad = replay()
    print(f"replay of 5,000 samples through MushroomRL's CarOnHill: largest next-state difference {largest}, "
          f"starting states that differ {bad}; rewards, absorbing and last flags equal", flush=True)
    for seed in range(args.seeds):
        seed_everything(seed)
        mdp = CarOnHill()
        s, a, r, _, _, last = parse_dataset(Core(make_agent(mdp), mdp).evaluate(n_episodes=1000, quiet=True))
        print(f"seed {seed} MushroomRL: {describe(s, a, r, last)}", flush=True)
        s, a, r, _, _, last = generate_samples(BaseCarOnHill(obj_name="c", verbosity=0), 55_000,
                                               spawn_seeds(seed, 1)[0])
        print(f"seed {seed} ours:       {describe(s, a, r, last)}", flush=True)


if __name__ == "__main__":
    main()
