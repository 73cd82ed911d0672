"""Reproduction (c): the genetic tuner on ARLO's LQG SAC experiment, scaled down, against the
Riccati optimum.

    nice -n 15 python benchmarks/reproduce/genetic_lqg_sac.py --seeds 2

ARLO's LQG (as the ARLO reference defines it, and as ``benchmarks/bench_online.py lqg``): A = I2,
B = [[1, 0, 0], [0, 0, 1]], Q = 0.7 I2, R = 0.3 I3, max_pos = max_action = 3.5, env_noise = 0.1 I2,
horizon 15, gamma 0.9.
``TunerGenetic`` tunes ``ModelGenerationMushroomOnlineSAC``'s ``actor_lr`` and ``critic_lr``
(log-uniform first mutations in [1e-4, 1e-2]) and ``n_features`` ([8, 64]); scaled down to
``--agents`` agents (default 4) x ``--generations`` (default 3), 'best_performant_elitism', each
trial one SAC run of 500 replay-fill + ``--steps`` (default 1,500) steps, batch 64.  The score is
``DiscountedReward`` over 100 batch episodes (the same 100 episode seeds for every policy); the
best configuration is re-evaluated on 3 held-out seeds.  The reference is the return of the
Riccati gain (``LQG.get_optimal_K()``) on the same 100 episodes: no learnt linear-Gaussian
problem can beat it in expectation.

``--seeds N`` runs N independent tunings (tuner seeder 0..N-1); the figure is each tuning's best
agent on its held-out seeds.  A rerun resumes: trials are replayed from each tuning's table and
stages served from the store.  Writes ``out/genetic_lqg_sac.json`` and
``out/genetic_lqg_sac_curves.html`` (best score so far against trials, per tuning).
"""

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # common (which puts the repository on the path)

import common  # noqa: E402

from arlo_dag import (  # noqa: E402
    DiscountedReward,
    Integer,
    LoadSameEnv,
    Real,
    TunerGenetic,
    load_tuning,
)
from stages import ModelGenerationMushroomOnlineSAC  # noqa: E402


def tunable_sac(metric, steps):
    block = ModelGenerationMushroomOnlineSAC(metric, "sac", verbosity=0)
    block.set_param_values(initial_replay_size=500, batch_size=64, n_episodes=None, n_episodes_per_fit=None,
                           n_steps=steps, n_steps_per_fit=1, n_epochs=1)
    params = block.get_params()
    for name, value in (("actor_lr", 1e-3), ("critic_lr", 1e-3)):
        params[name] = Real(hp_name=name, current_actual_value=value, range_of_values=[1e-4, 1e-2], log=True,
                            to_mutate=True, obj_name=f"{name}_sac")
    params["n_features"] = Integer(hp_name="n_features", current_actual_value=16, range_of_values=[8, 64],
                                   to_mutate=True, obj_name="n_features_sac")
    block.set_params(params)
    return block


OPTIONS = (("--agents", {"type": int, "default": 4}), ("--generations", {"type": int, "default": 3}),
           ("--steps", {"type": int, "default": 1500, "help": "SAC steps per trial after the replay fill"}))


def main():
    metric = DiscountedReward("dr100", n_episodes=100, batch=True, verbosity=0)
    args, env, optimum = common.riccati_start(__doc__.splitlines()[0], 2, OPTIONS, common.arlo_lqg, metric,
                                              "(100 episodes)")
    holdout, tuning_best, curves, wall, best_params = {}, {}, {}, {}, {}
    for seed in common.seed_range(args):
        start = time.perf_counter()
        tuner = TunerGenetic(block_to_opt=tunable_sac(metric, args.steps), eval_metric=metric,
                             input_loader=LoadSameEnv(obj_name="same_env", verbosity=0),
                             obj_name=f"genetic_lqg_sac_seed{seed}", seeder=seed, n_agents=args.agents,
                             n_generations=args.generations, prob_point_mutation=0.5,
                             tuning_mode="best_performant_elitism", n_seeds=1, n_holdout_seeds=3,
                             output_save_periodicity=100, create_heatmap=False, progress=False, verbosity=0)
        tuner.tune(env=env, store=args.store, run_dir=common.out_path("tunings"))
        summary = tuner.summary()
        holdout[seed] = summary["holdout"]["eval_mean"]
        tuning_best[seed] = summary["best_eval_mean"]
        best_params[seed] = summary["best_params"]
        trials = load_tuning(tuner.run_dir).trials.sort_values("trial")
        scores = trials["eval_mean"].to_numpy(dtype=float)
        curves[seed] = {int(t) + 1: float(b) for t, b in zip(trials["trial"], np.fmax.accumulate(scores))}
        wall[seed] = common.seconds_since(start)
        print(f"tuning seed {seed}: best trial {summary['best_eval_mean']:.4f} (tuning), "
              f"{holdout[seed]:.4f} on held-out seeds, params {best_params[seed]} ({wall[seed]} s, "
              f"{summary['n_trials_run_this_call']} trials run)", flush=True)
    stats, gap = common.compare("genetic SAC LQG (best agent, held-out)", holdout, optimum,
                                f"Riccati optimum {optimum:.4f}")
    html = common.write_curves(common.out_path("genetic_lqg_sac_curves.html"),
                               "TunerGenetic on SAC, ARLO's LQG: best score so far", curves, x_title="trials",
                               y_title="DiscountedReward (100 episodes)", reference=optimum,
                               reference_text="Riccati optimum")
    common.finish("genetic_lqg_sac", {"row": "TunerGenetic on SAC, ARLO's LQG, scaled down", "summary": stats,
                                      "reference": optimum, "reference_text": "Riccati optimum", "difference_se": gap,
                                      "tuning_best": tuning_best, "best_params": best_params, "agents": args.agents,
                                      "generations": args.generations, "steps_per_trial": args.steps,
                                      "seconds": wall, "command": common.command_line(), "html": html}, html)


if __name__ == "__main__":
    main()
