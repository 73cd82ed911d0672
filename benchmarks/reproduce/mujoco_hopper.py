"""Reproduction (d): PPO and SAC on BaseHopper (gymnasium Hopper-v5), against mushroom-rl-benchmark.

    nice -n 15 python benchmarks/reproduce/mujoco_hopper.py --algos ppo,sac --steps 300000 --seeds 5

The reference (mushroom-rl-benchmark, Hopper-v3, 25 runs, 30,000 steps per epoch, 10 test
episodes): after 300k steps PPO about 1,264 and SAC about 2,309 mean (undiscounted) return.  The
benchmark's settings, used here: horizon 1000, gamma 0.99;
PPO: actor and critic lr 3e-4, networks of two hidden layers of 32 ReLU units, std_0 1, batch 64,
4 policy epochs per fit, eps 0.2, lambda 0.95, a fit every 3,000 steps;
SAC: actor lr 1e-4, critic lr 3e-4, networks of two hidden layers of 256 units, batch 256,
initial replay 5,000, max replay 500,000, warm-up 10,000 transitions, tau 5e-3, lr_alpha 3e-4,
a fit every step.  The networks are ``two_hidden.TwoHiddenActor`` / ``TwoHiddenCritic`` (our
``stages.common.networks`` have one hidden layer).  After each epoch of ``--epoch-steps`` steps the
policy is scored by ``DiscountedReward`` with ``gamma`` set to 1 for evaluation (the undiscounted
return the benchmark reports as R) over 10 episodes; our output policy is deterministic (the
mean action), the benchmark scores its stochastic policy.

Resume: each (algorithm, seed) is its own ``OnlineRLPipeline`` learnt through the store, so a
killed run, rerun, serves every finished (algorithm, seed) from the store, and the one that was
running continues from its last finished epoch: PPO and SAC declare ``n_epochs`` as their budget
(budget continuation), so the training stage stores its whole state (networks, optimisers, replay memory,
generators) after each epoch and a rerun resumes from the largest stored one.  Writes
``out/mujoco_hopper_<algos>.json`` and ``out/mujoco_hopper_<algo>_curves.html``.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # common (which puts the repository on the path)

import common  # noqa: E402
from two_hidden import TwoHiddenActor, TwoHiddenCritic  # noqa: E402

from arlo_dag import ArloValueError, DiscountedReward, OnlineRLPipeline  # noqa: E402
from stages import BaseHopper, ModelGenerationMushroomOnlinePPO, ModelGenerationMushroomOnlineSAC  # noqa: E402

REFERENCES = {"ppo": (1264.0, "about 1,264 (mushroom-rl-benchmark Hopper-v3 PPO, 300k steps, 25 runs)"),
              "sac": (2309.0, "about 2,309 (mushroom-rl-benchmark Hopper-v3 SAC, 300k steps, 25 runs)")}


def configure(algo, metric, seed, epoch_steps, n_epochs):
    """The block of ``algo`` with mushroom-rl-benchmark's Hopper settings."""
    if algo == "ppo":
        if epoch_steps % 3000:
            raise ArloValueError(f"--epoch-steps must be a multiple of PPO's 3,000 steps per fit, got {epoch_steps}.")
        block = ModelGenerationMushroomOnlinePPO(metric, "ppo", seeder=seed, verbosity=0)
        block.set_param_values(actor_lr=3e-4, critic_lr=3e-4, n_features=32, network=TwoHiddenActor, std_0=1.0,
                               batch_size=64, n_epochs_policy=4, eps_ppo=0.2, lam=0.95, n_episodes=None,
                               n_episodes_per_fit=None, n_steps=epoch_steps, n_steps_per_fit=3000, n_epochs=n_epochs)
    else:
        block = ModelGenerationMushroomOnlineSAC(metric, "sac", seeder=seed, verbosity=0)
        block.set_param_values(actor_lr=1e-4, critic_lr=3e-4, n_features=256, actor_network_mu=TwoHiddenActor,
                               actor_network_sigma=TwoHiddenActor, critic_network=TwoHiddenCritic, batch_size=256,
                               initial_replay_size=5000, max_replay_size=500000, warmup_transitions=10000,
                               tau=5e-3, lr_alpha=3e-4, n_episodes=None, n_episodes_per_fit=None,
                               n_steps=epoch_steps, n_steps_per_fit=1, n_epochs=n_epochs)
    return block


def main():
    parser = common.base_parser(__doc__.splitlines()[0], seeds=2)
    parser.add_argument("--algos", default="ppo,sac", help="comma-separated: ppo, sac")
    parser.add_argument("--steps", type=int, default=300_000, help="steps per run after SAC's replay fill (300k)")
    parser.add_argument("--epoch-steps", type=int, default=30_000, help="steps between evaluations (30k)")
    parser.add_argument("--test-episodes", type=int, default=10)
    args = parser.parse_args()
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    unknown = [a for a in algos if a not in REFERENCES]
    if unknown or args.steps < args.epoch_steps or args.steps % args.epoch_steps:
        raise ArloValueError(f"bad arguments: algos {unknown} unknown, or --steps ({args.steps}) not a multiple of "
                             f"--epoch-steps ({args.epoch_steps}).")
    n_epochs = args.steps // args.epoch_steps
    env = BaseHopper(obj_name="hopper", horizon=1000, gamma=0.99, verbosity=0)
    metric = DiscountedReward("return", n_episodes=args.test_episodes, env_dict_of_params={"gamma": 1.0}, batch=True,
                              verbosity=0)
    results = {}
    for algo in algos:
        curves, finals, wall = {}, {}, {}
        for seed in common.seed_range(args):
            block = configure(algo, metric, seed, args.epoch_steps, n_epochs)
            pipe = OnlineRLPipeline(list_of_block_objects=[block], eval_metric=metric,
                                    obj_name=f"hopper_{algo}_seed{seed}", seeder=seed, verbosity=0)
            out, curves[seed], finals[seed], wall[seed] = common.learn_curve(pipe, env, args.store)
            print(f"{algo} seed {seed}: return {finals[seed]:.1f} after {out.extras['n_steps_total']} steps "
                  f"({wall[seed]} s, stages {common.stage_status(pipe)})", flush=True)
        ref, text = REFERENCES[algo]
        summary, gap = common.compare(f"{algo.upper()} Hopper-v5 at {args.steps} steps", finals, ref, text)
        suffix = f"_from_seed{args.first_seed}" if args.first_seed else ""
        html = common.write_curves(common.out_path(f"mujoco_hopper_{algo}{suffix}_curves.html"),
                                   f"{algo.upper()} on BaseHopper (v5): undiscounted return, 10 episodes", curves,
                                   y_title="return", reference=ref, reference_text="benchmark at 300k steps")
        results[algo] = {"summary": summary, "reference": ref, "reference_text": text, "difference_se": gap,
                         "seconds": wall, "html": html, "curves": curves}
    common.finish("mujoco_hopper_" + "_".join(algos) + suffix,
                  {"row": "PPO/SAC on BaseHopper v5", "steps": args.steps, "epoch_steps": args.epoch_steps,
                   "results": results, "command": common.command_line()})


if __name__ == "__main__":
    main()
