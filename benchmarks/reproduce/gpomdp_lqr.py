"""Reproduction (b): GPOMDP on an LQR-like LQG, against mushroom-rl-benchmark's LQR figure.

    nice -n 15 python benchmarks/reproduce/gpomdp_lqr.py --seeds 5

The reference (mushroom-rl-benchmark, ``cfg/env/LQR.yaml``, 25 runs, J about -1.5 at the end) is
MushroomRL's ``LQR.generate(dimensions=3, max_pos=1., max_action=1.)``: A = B = I3,
Q = diag(0.9, 0.1, 0.1), R = diag(0.1, 0.9, 0.9) (``eps`` 0.1, ``index`` 0), gamma 0.9, horizon 50,
no noise, state and action clipped to [-1, 1], every episode from (0.9, 0.9, 0.9); 100 epochs of
100 episodes, a fit every 25 episodes; GPOMDP with ``AdaptiveOptimizer(eps=1e-2)`` on a
``StateStdGaussianPolicy`` (linear mean from 0, linear std with every weight 0.25); J is the mean
discounted return of 10 test episodes of that (stochastic) policy after each epoch.

Ours: ``FixedStartLQG`` (``stages.LQG`` with those matrices, ``env_noise`` and ``controller_noise``
zero, and that fixed start: our LQG otherwise starts uniformly in [-max_pos, max_pos]) and
``ModelGenerationMushroomOnlineGPOMDP`` in an ``OnlineRLPipeline`` with the same policy object,
optimizer and loop; ``deterministic_output_policy=False`` so that each epoch's
``DiscountedReward`` (10 episodes) scores the stochastic policy, as the benchmark does.  Printed
beside: the Riccati optimum (``LQG.get_optimal_K()``) from the same start.

Each seed is its own pipeline run through the store: a rerun serves finished seeds.  Writes
``out/gpomdp_lqr.json`` and ``out/gpomdp_lqr_curves.html``.
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # common (which puts the repository on the path)

import common  # noqa: E402
from fixed_start_lqg import FixedStartLQG, lqr_generate_matrices  # noqa: E402
from mushroom_rl.approximators import Regressor  # noqa: E402
from mushroom_rl.approximators.parametric import LinearApproximator  # noqa: E402
from mushroom_rl.policy import StateStdGaussianPolicy  # noqa: E402
from mushroom_rl.utils.optimizers import AdaptiveOptimizer  # noqa: E402

from arlo_dag import Categorical, DiscountedReward, OnlineRLPipeline  # noqa: E402
from stages import ModelGenerationMushroomOnlineGPOMDP  # noqa: E402

REFERENCE = -1.5
REFERENCE_TEXT = "about -1.5 (mushroom-rl-benchmark GPOMDP on LQR, 25 runs, 100 epochs)"


def make_env():
    A, B, Q, R = lqr_generate_matrices(3)
    zero = np.zeros((3, 3))
    return FixedStartLQG("lqr3", initial_state=[0.9, 0.9, 0.9], A=A, B=B, Q=Q, R=R, max_pos=1.0, max_action=1.0,
                         env_noise=zero, controller_noise=zero, horizon=50, gamma=0.9, verbosity=0)


def benchmark_policy(dim=3):
    """mushroom-rl-benchmark's PolicyGradientBuilder policy: linear mean (zeros), linear std (weights 0.25)."""
    mu = Regressor(LinearApproximator, input_shape=(dim,), output_shape=(dim,))
    sigma = Regressor(LinearApproximator, input_shape=(dim,), output_shape=(dim,))
    sigma.set_weights(0.25 * np.ones(sigma.weights_size))
    return StateStdGaussianPolicy(mu, sigma)


def make_pipeline(seed, metric, n_epochs, n_episodes):
    block = ModelGenerationMushroomOnlineGPOMDP(metric, "gpomdp", seeder=seed, verbosity=0,
                                                deterministic_output_policy=False)
    block.set_param_values(n_epochs=n_epochs, n_episodes=n_episodes, n_episodes_per_fit=25, n_steps=None,
                           n_steps_per_fit=None)
    params = block.get_params()
    params["policy"] = Categorical(hp_name="policy", current_actual_value=benchmark_policy(), obj_name="policy_gpomdp")
    params["optimizer"] = Categorical(hp_name="optimizer", current_actual_value=AdaptiveOptimizer(eps=1e-2),
                                      obj_name="optimizer_gpomdp")
    block.set_params(params)
    return OnlineRLPipeline(list_of_block_objects=[block], eval_metric=metric, obj_name=f"gpomdp_lqr_seed{seed}",
                            seeder=seed, verbosity=0)


OPTIONS = (("--epochs", {"type": int, "default": 100}),
           ("--episodes", {"type": int, "default": 100, "help": "episodes per epoch (default 100)"}))


def main():
    metric = DiscountedReward("J", n_episodes=10, batch=False, verbosity=0)
    args, env, optimum = common.riccati_start(__doc__.splitlines()[0], 5, OPTIONS, make_env, metric,
                                              "from (0.9, 0.9, 0.9)")
    curves, finals, wall = {}, {}, {}
    for seed in common.seed_range(args):
        pipe = make_pipeline(seed, metric, args.epochs, args.episodes)
        _, curves[seed], finals[seed], wall[seed] = common.learn_curve(pipe, env, args.store)
        print(f"seed {seed}: final J {finals[seed]:.4f}, best {max(curves[seed].values()):.4f} ({wall[seed]} s, "
              f"stages {common.stage_status(pipe)})", flush=True)
    summary, gap = common.compare(f"GPOMDP LQR (J after {args.epochs} epochs)", finals, REFERENCE, REFERENCE_TEXT)
    html = common.write_curves(common.out_path("gpomdp_lqr_curves.html"), "GPOMDP on the LQR-like LQG (J per epoch)",
                               curves, y_title="J (10 episodes)", reference=REFERENCE,
                               reference_text="benchmark ~ -1.5")
    common.finish("gpomdp_lqr", {"row": "GPOMDP on LQR-like LQG", "summary": summary, "reference": REFERENCE,
                                 "reference_text": REFERENCE_TEXT, "difference_se": gap, "riccati_optimum": optimum,
                                 "epochs": args.epochs, "episodes_per_epoch": args.episodes, "seconds": wall,
                                 "command": common.command_line(), "html": html, "curves": curves}, html)


if __name__ == "__main__":
    main()
