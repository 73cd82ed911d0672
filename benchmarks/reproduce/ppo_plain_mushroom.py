"""Reproduction (d), PPO / SAC on Hopper, diagnosis: plain MushroomRL PPO on Hopper, with and without state
standardisation.

    nice -n 5 python benchmarks/reproduce/ppo_plain_mushroom.py --preprocess standardize --seeds 3
    nice -n 5 python benchmarks/reproduce/ppo_plain_mushroom.py --preprocess none --seeds 3

Our PPO block scores below mushroom-rl-benchmark's Hopper PPO figure (about 1,264 after 300k steps).  One
version of the benchmark's ``PPOBuilder`` adds MushroomRL's ``StandardizationPreprocessor`` (states
standardised by a running mean and deviation, clipped at 10) by default; our block has no preprocessor.
This script runs the benchmark's PPO on plain MushroomRL 1.10.1 (``Core``, ``PPO``,
``GaussianTorchPolicy``; no arlo_dag block, engine or metric) with the benchmark's settings (see
``mujoco_hopper.py``), on the same environment as our row (``stages.BaseHopper``: gymnasium Hopper-v5,
horizon 1000, gamma 0.99), with or without that preprocessor, and scores it as the benchmark does:
``Core.evaluate`` over 10 episodes of the stochastic policy after each epoch of 30,000 steps, the
undiscounted return R.  Seeds: numpy's and torch's global generators and the environment.
Writes ``out/ppo_plain_mushroom_<preprocess>[_from_seed<N>].json``.
"""

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import base_parser, command_line, print_comparison, summarise, write_result  # noqa: E402
from two_hidden import TwoHiddenActor  # noqa: E402

REFERENCE = (1264.0, "about 1,264 (mushroom-rl-benchmark Hopper-v3 PPO, 300k steps, 25 runs)")


def run_seed(seed, preprocess, n_epochs, epoch_steps, test_episodes):
    """One PPO run: ``{step: R}`` after each epoch (step 0: the untrained policy)."""
    import torch
    import torch.nn.functional as F
    import torch.optim as optim
    from mushroom_rl.algorithms.actor_critic import PPO
    from mushroom_rl.core import Core
    from mushroom_rl.policy import GaussianTorchPolicy
    from mushroom_rl.utils.dataset import compute_J
    from mushroom_rl.utils.preprocessors import StandardizationPreprocessor

    from stages import BaseHopper

    np.random.seed(seed)
    torch.manual_seed(seed)
    mdp = BaseHopper(obj_name="hopper", horizon=1000, gamma=0.99, verbosity=0)
    mdp.seed(seed)
    info = mdp.info
    policy = GaussianTorchPolicy(TwoHiddenActor, info.observation_space.shape, info.action_space.shape, std_0=1.0,
                                 n_features=32)
    critic_params = dict(network=TwoHiddenActor, optimizer={"class": optim.Adam, "params": {"lr": 3e-4}},
                         loss=F.mse_loss, n_features=32, batch_size=64, input_shape=info.observation_space.shape,
                         output_shape=(1,))
    agent = PPO(info, policy, actor_optimizer={"class": optim.Adam, "params": {"lr": 3e-4}},
                critic_params=critic_params, n_epochs_policy=4, batch_size=64, eps_ppo=0.2, lam=0.95, ent_coeff=0.0)
    if preprocess == "standardize":
        agent.add_preprocessor(StandardizationPreprocessor(mdp_info=info))
    core = Core(agent, mdp)

    def score():
        dataset = core.evaluate(n_episodes=test_episodes, quiet=True)
        return float(np.mean(compute_J(dataset, 1.0)))

    curve = {0: score()}
    for epoch in range(1, n_epochs + 1):
        core.learn(n_steps=epoch_steps, n_steps_per_fit=3000, quiet=True)
        curve[epoch * epoch_steps] = score()
    return curve


def main():
    parser = base_parser(__doc__.splitlines()[0], seeds=3)
    parser.add_argument("--preprocess", choices=("standardize", "none"), default="standardize")
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--epoch-steps", type=int, default=30_000)
    parser.add_argument("--test-episodes", type=int, default=10)
    args = parser.parse_args()
    n_epochs = args.steps // args.epoch_steps
    curves, finals, wall = {}, {}, {}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        start = time.perf_counter()
        curves[seed] = run_seed(seed, args.preprocess, n_epochs, args.epoch_steps, args.test_episodes)
        finals[seed] = curves[seed][max(curves[seed])]
        wall[seed] = round(time.perf_counter() - start, 1)
        print(f"plain PPO ({args.preprocess}) seed {seed}: R {finals[seed]:.1f} after {args.steps} steps "
              f"({wall[seed]} s)", flush=True)
    summary = summarise([finals[s] for s in sorted(finals)])
    gap = print_comparison(f"plain MushroomRL PPO, Hopper-v5, {args.preprocess}, {args.steps} steps", summary,
                           *REFERENCE)
    suffix = f"_from_seed{args.first_seed}" if args.first_seed else ""
    path = write_result(f"ppo_plain_mushroom_{args.preprocess}{suffix}",
                        {"row": "PPO Hopper diagnosis", "preprocess": args.preprocess, "summary": summary,
                         "difference_se": gap, "curves": curves, "seconds": wall, "command": command_line()})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
