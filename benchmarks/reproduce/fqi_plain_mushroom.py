"""Diagnostic for reproduction (a), FQI on CarOnHill: MushroomRL's ``examples/car_on_hill_fqi.py`` run on
plain MushroomRL.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/reproduce/fqi_plain_mushroom.py --seeds 10
    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/reproduce/fqi_plain_mushroom.py --seeds 10 --data ours

The example, as MushroomRL has it (``np.random.seed()`` there; here numpy's, torch's and
``random``'s generators are seeded with the seed): ``CarOnHill()`` (horizon 100, gamma 0.95),
``EpsGreedy(epsilon=Parameter(1))``, ``FQI`` with ``ExtraTreesRegressor`` (50 trees,
``min_samples_split`` 5, ``min_samples_leaf`` 2; no ``random_state``, so the trees draw from
numpy's global generator), 20 iterations; one evaluation episode before learning (the example
renders it; here it is not rendered, but it is run, so the random stream is the example's);
``Core.learn(n_episodes=1000, n_episodes_per_fit=1000)``; epsilon set to 0; ``Core.evaluate``
from the 289 starts ``[0.125 i, 0.375 j]``, ``i, j = -8 .. 8``; the score is the mean of
``compute_J(dataset, gamma)``.  No arlo_dag code runs with ``--data mushroom`` (the default).

``--data ours`` replaces only the data: the 55,000 samples that our pipeline's data block
(``DataGenerationRandomUniformPolicy``, seeder = the seed, as ``fqi_car_on_hill.py``) collects,
fitted and scored by the same MushroomRL code (generators seeded with the seed before the fit).
``--data ours-episodes`` uses our data block's random stream but cuts the data at exactly 1,000
episodes (as MushroomRL's ``Core.learn`` collects), to separate "which random actions" from
"how many samples".

Prints each seed's score and its dataset (samples, episodes, successes +1, failures -1,
episodes cut by the horizon), then mean, std and 95 % CI beside the published 0.25-0.29; writes
``out/fqi_plain_mushroom_<data>.json``.
"""

import os
import random
import sys
import time

import numpy as np
import torch
from mushroom_rl.algorithms.value import FQI
from mushroom_rl.core import Core
from mushroom_rl.environments import CarOnHill
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.dataset import compute_J, parse_dataset
from mushroom_rl.utils.parameters import Parameter
from sklearn.ensemble import ExtraTreesRegressor

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import base_parser, command_line, print_comparison, summarise, write_result  # noqa: E402

REFERENCE = (0.25, 0.29)
REFERENCE_TEXT = "0.25-0.29 (MushroomRL's CarOnHill FQI example, seeds 0-2)"


def seed_everything(seed):
    np.random.seed(seed)
    torch.manual_seed(seed)
    random.seed(seed)


def grid_starts():
    """The example's 289 initial states, in its order (position outer, velocity inner)."""
    return np.array([[0.125 * i, 0.375 * j] for i in range(-8, 9) for j in range(-8, 9)])


def make_agent(mdp):
    approximator_params = dict(input_shape=mdp.info.observation_space.shape, n_actions=mdp.info.action_space.n,
                               n_estimators=50, min_samples_split=5, min_samples_leaf=2)
    return FQI(mdp.info, EpsGreedy(epsilon=Parameter(value=1.0)), ExtraTreesRegressor,
               approximator_params=approximator_params, n_iterations=20, quiet=True)


def score(core, mdp):
    core.agent.policy.set_epsilon(Parameter(0.0))
    dataset = core.evaluate(initial_states=grid_starts(), quiet=True)
    return float(np.mean(compute_J(dataset, mdp.info.gamma)))


def data_stats(dataset):
    _, _, r, _, absorbing, last = parse_dataset(dataset)
    return {"samples": int(len(r)), "episodes": int(last.sum()), "successes": int((r == 1).sum()),
            "failures": int((r == -1).sum()), "horizon_cut": int((last.astype(bool) & ~absorbing.astype(bool)).sum())}


def our_dataset(seed, n_samples=55_000, whole_episodes=None):
    """Our data block's samples for ``seed`` as MushroomRL's list of transitions (optionally the first
    ``whole_episodes`` episodes of a longer run)."""
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    from fqi_car_on_hill import make_pipeline

    from stages import BaseCarOnHill, GridStartsDiscountedReward

    env = BaseCarOnHill(obj_name="car_on_hill", verbosity=0)
    metric = GridStartsDiscountedReward("g", verbosity=0)
    n = n_samples if whole_episodes is None else 130 * whole_episodes
    data_block = make_pipeline(seed, metric, n_samples=n).list_of_block_objects[0]
    dataset = data_block.learn(env=env, store=False).train_data.dataset
    if whole_episodes is not None:
        ends = np.flatnonzero([step[-1] for step in dataset])
        dataset = dataset[:ends[whole_episodes - 1] + 1]
    return dataset


def experiment(seed, data="mushroom"):
    """One run of the example for ``seed``; returns (score, dataset statistics)."""
    seed_everything(seed)
    mdp = CarOnHill()
    agent = make_agent(mdp)
    core = Core(agent, mdp)
    if data == "mushroom":
        seen = []
        fit = agent.fit

        def fit_and_keep(dataset, **info):  # Core.learn keeps no dataset: note the one it fits on
            seen.append(data_stats(dataset))
            return fit(dataset, **info)

        agent.fit = fit_and_keep
        core.evaluate(n_episodes=1, quiet=True)  # the example's rendered episode before learning
        core.learn(n_episodes=1000, n_episodes_per_fit=1000, quiet=True)
        stats = seen[0]
    else:
        collected = our_dataset(seed, whole_episodes=1000 if data == "ours-episodes" else None)
        seed_everything(seed)
        agent.fit(collected)
        stats = data_stats(collected)
    return score(core, mdp), stats


def main():
    parser = base_parser(__doc__.splitlines()[0], seeds=3)
    parser.add_argument("--data", choices=("mushroom", "ours", "ours-episodes"), default="mushroom")
    args = parser.parse_args()
    scores, stats, wall = {}, {}, {}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        start = time.perf_counter()
        scores[seed], stats[seed] = experiment(seed, args.data)
        wall[seed] = round(time.perf_counter() - start, 1)
        print(f"seed {seed} ({args.data} data): {scores[seed]:.4f}  {stats[seed]}  ({wall[seed]} s)", flush=True)
    summary = summarise([scores[s] for s in sorted(scores)])
    gap = print_comparison(f"plain MushroomRL FQI, {args.data} data", summary, REFERENCE, REFERENCE_TEXT)
    row = f"fqi_plain_mushroom_{args.data.replace('-', '_')}"
    if args.first_seed:
        row += f"_from{args.first_seed}"
    path = write_result(row, {"row": f"plain MushroomRL car_on_hill_fqi example, {args.data} data",
                              "summary": summary, "scores": scores, "data": stats, "reference": REFERENCE,
                              "difference_se": gap, "seconds": wall, "command": command_line()})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
