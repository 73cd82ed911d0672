"""Diagnostic for reproduction (a), FQI on CarOnHill: MushroomRL's own CarOnHill FQI example, run
directly (no arlo_dag).

    nice -n 15 python benchmarks/reproduce/fqi_car_on_hill_direct.py --seeds 2

The control experiment: the published 0.25-0.29 came from MushroomRL's example with the library
versions of its time; this runs the example's code path (``Core.learn(n_episodes=1000,
n_episodes_per_fit=1000)`` with ``EpsGreedy(1)``, ``FQI`` with 50 extra-trees, 20 iterations,
``Core.evaluate(initial_states=...)`` over the 289 starts, ``compute_J``) on the versions installed
here, seeding numpy's global generator with the seed as the example's test does.  If it lands where
our pipeline does, the gap to the published figure is the installed versions, not our blocks.

``--swap-data`` crosses the two halves for each seed: MushroomRL's 1,000 random episodes fitted and
scored by our ``ModelGenerationMushroomOfflineFQI`` + ``GridStartsDiscountedReward``, and our data
block's 55,000 samples (served from the reproduction's store) fitted and scored by MushroomRL.
"""

import argparse
import os
import sys
import time

import numpy as np
from mushroom_rl.algorithms.value import FQI
from mushroom_rl.core import Core
from mushroom_rl.environments import CarOnHill
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.dataset import compute_J
from mushroom_rl.utils.parameters import Parameter
from sklearn.ensemble import ExtraTreesRegressor


def mushroom_random_data(seed, mdp):
    """1,000 episodes of EpsGreedy(1) from MushroomRL's Core (the example's learn() data)."""
    np.random.seed(seed)
    agent = FQI(mdp.info, EpsGreedy(epsilon=Parameter(value=1.0)), ExtraTreesRegressor,
                approximator_params=dict(input_shape=mdp.info.observation_space.shape,
                                         n_actions=mdp.info.action_space.n), n_iterations=1, quiet=True)
    return Core(agent, mdp).evaluate(n_episodes=1000, quiet=True)


def mushroom_fit_and_score(seed, mdp, dataset):
    np.random.seed(seed)
    approximator_params = dict(input_shape=mdp.info.observation_space.shape, n_actions=mdp.info.action_space.n,
                               n_estimators=50, min_samples_split=5, min_samples_leaf=2)
    agent = FQI(mdp.info, EpsGreedy(epsilon=Parameter(value=0.0)), ExtraTreesRegressor,
                approximator_params=approximator_params, n_iterations=20, quiet=True)
    agent.fit(dataset)
    starts = np.array([[0.125 * i, 0.375 * j] for i in range(-8, 9) for j in range(-8, 9)])
    return float(np.mean(compute_J(Core(agent, mdp).evaluate(initial_states=starts, quiet=True), mdp.info.gamma)))


def swap_data(seed, store):
    """(MushroomRL data -> our FQI + metric, our data -> MushroomRL FQI + evaluation) for ``seed``."""
    from fqi_car_on_hill import make_pipeline
    from mushroom_rl.utils.dataset import parse_dataset

    from arlo_dag import TabularDataSet
    from stages import BaseCarOnHill, GridStartsDiscountedReward

    env, metric = BaseCarOnHill(obj_name="car_on_hill", verbosity=0), GridStartsDiscountedReward("g", verbosity=0)
    mdp = CarOnHill()
    s, a, r, ns, ab, last = parse_dataset(mushroom_random_data(seed, mdp))
    theirs = TabularDataSet.from_arrays(s, a.astype(np.int64), r, ns, ab.astype(float), last.astype(float),
                                        observation_space=env.observation_space, action_space=env.action_space,
                                        discrete_actions=True, discrete_observations=False, gamma=env.gamma,
                                        horizon=env.horizon, obj_name="mushroom_data", seeder=seed)
    data_block, fqi_block = make_pipeline(seed, metric).list_of_block_objects
    ours_on_theirs = metric.evaluate(fqi_block.learn(train_data=theirs, store=False), env=env)
    our_data = data_block.learn(env=env, store=store).train_data
    theirs_on_ours = mushroom_fit_and_score(seed, mdp, our_data.dataset)
    return len(r), ours_on_theirs, theirs_on_ours


def experiment(seed):
    np.random.seed(seed)
    mdp = CarOnHill()
    pi = EpsGreedy(epsilon=Parameter(value=1.0))
    approximator_params = dict(input_shape=mdp.info.observation_space.shape, n_actions=mdp.info.action_space.n,
                               n_estimators=50, min_samples_split=5, min_samples_leaf=2)
    agent = FQI(mdp.info, pi, ExtraTreesRegressor, approximator_params=approximator_params, n_iterations=20,
                quiet=True)
    core = Core(agent, mdp)
    core.learn(n_episodes=1000, n_episodes_per_fit=1000, quiet=True)
    agent.policy.set_epsilon(Parameter(0.0))
    starts = np.array([[0.125 * i, 0.375 * j] for i in range(-8, 9) for j in range(-8, 9)])
    dataset = core.evaluate(initial_states=starts, quiet=True)
    return float(np.mean(compute_J(dataset, mdp.info.gamma)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--swap-data", action="store_true", help="cross the data and the fit (see the docstring)")
    parser.add_argument("--store", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "out", "store"))
    args = parser.parse_args()
    if args.swap_data:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        for seed in range(args.seeds):
            n, ours, theirs = swap_data(seed, args.store)
            print(f"seed {seed}: MushroomRL's data ({n} samples) -> our FQI block + metric: {ours:.4f}; "
                  f"our data block's 55,000 samples -> MushroomRL FQI + evaluate: {theirs:.4f}", flush=True)
        return
    for seed in range(args.seeds):
        start = time.perf_counter()
        print(f"MushroomRL direct, seed {seed}: {experiment(seed):.4f} ({time.perf_counter() - start:.1f} s)",
              flush=True)


if __name__ == "__main__":
    main()
