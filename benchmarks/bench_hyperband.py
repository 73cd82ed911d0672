"""Hyperband whose promotions continue, against the same brackets run with restarts.

    OMP_NUM_THREADS=1 python benchmarks/bench_hyperband.py [--seeds 0,1,2] [--quick]

``TunerOptuna(strategy="hyperband", eta=3, sampler="RANDOM")`` over FQI's ``n_iterations`` in [1, 27] (and
``n_estimators`` in [5, 15], ``min_samples_split`` in [2, 10]) on 3,000 random CarOnHill samples, evaluated
on 3 episodes, each run in a fresh Python process and store: once as the engine runs it (a promoted
configuration continues from its lower rung's budget point) and once with ``$ARLO_DAG_NO_CONTINUATION=1``
(every evaluation fits from scratch: Hyperband with restarts, as Ray Tune's and Optuna's schedulers
run it).  Per seed: FQI iterations fitted, the tuning's seconds, and whether both runs have the same
trials, scores and best configuration.  ``--quick``: n_iterations in [1, 9].

``--problem dqn``: the same over DQN's ``n_epochs`` in [1, 9] on CartPole (``lr`` in [1e-3, 1e-2] tuned too;
300 steps per epoch after a 100-step replay fill, DiscountedReward 3 episodes), with epochs in place of
iterations (the training node's budget points).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _dqn(high):
    """A DQN on CartPole whose ``n_epochs`` (in [1, high]) and ``lr`` are tuned, and its environment."""
    from mushroom_rl.utils.parameters import Parameter

    from arlo_dag import DiscountedReward, Integer, Real
    from stages import BaseCartPole, ModelGenerationMushroomOnlineDQN

    metric = DiscountedReward(obj_name="dr", n_episodes=3, batch=True, verbosity=0)
    block = ModelGenerationMushroomOnlineDQN(metric, "dqn", verbosity=0)
    block.set_param_values(initial_replay_size=100, n_episodes=None, n_episodes_per_fit=None, n_steps=300,
                           n_steps_per_fit=1, epsilon=Parameter(0.1), target_update_frequency=100)
    params = block.get_params()
    params["n_epochs"] = Integer(hp_name="n_epochs", current_actual_value=1, range_of_values=[1, high],
                                 to_mutate=True, obj_name="n_epochs_dqn")
    params["lr"] = Real(hp_name="lr", current_actual_value=1e-2, range_of_values=[1e-3, 1e-2], to_mutate=True,
                        obj_name="lr_dqn")
    block.set_params(params)
    return block, metric, BaseCartPole("cartpole", horizon=100, verbosity=0)


def child(seed, high, problem="fqi"):
    from arlo_dag import LoadSameEnv, TunerOptuna
    from arlo_dag.engine import continuation
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

    if problem == "dqn":
        pipe, metric, env = _dqn(high)
        counted = "/train"  # the training node's epochs (its evaluation node offers points too)
    else:
        metric = car_on_hill_metric(3)
        pipe = tunable_offline_pipeline(metric, n_samples=3000, n_iterations=(1, 1, high), n_estimators=(10, 5, 15),
                                        min_samples_split=(2, 2, 10))
        env, counted = car_on_hill_env(), None
    with tempfile.TemporaryDirectory() as tmp:
        tuner = TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="hb",
                            strategy="hyperband", eta=3, sampler="RANDOM", seeder=seed, n_holdout_seeds=0,
                            run_dir=os.path.join(tmp, "run"), verbosity=0, progress=False, create_heatmap=False)
        before = continuation.points_offered(counted)
        t = time.perf_counter()
        tuner.tune(env=env, store=os.path.join(tmp, "store"))
        seconds = time.perf_counter() - t
        df = tuner.trials_dataframe()
        params = sorted(c for c in df.columns if c.startswith("param:"))
        best = df.loc[df.eval_mean.idxmax()]
        print(json.dumps({"iterations": continuation.points_offered(counted) - before, "seconds": seconds,
                          "evaluations": len(df), "budget_sum": int(df.budget.sum()),
                          "trials": [[float(v) for v in row] + [float(s)] for row, s in zip(df[params].values,
                                                                                            df.eval_mean)],
                          "best": [float(best[c]) for c in params], "best_score": float(best.eval_mean)}))


def run(seed, high, restarts, problem="fqi"):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("ARLO_DAG_POINT_EVERY", None)
    env.pop("ARLO_DAG_NO_CONTINUATION", None)
    if restarts:
        env["ARLO_DAG_NO_CONTINUATION"] = "1"
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", str(seed), str(high), "--problem",
                          problem], env=env,
                         capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated tuner seeds")
    ap.add_argument("--quick", action="store_true", help="n_iterations in [1, 9]")
    ap.add_argument("--problem", choices=("fqi", "dqn"), default="fqi", help="FQI's n_iterations on CarOnHill, or "
                    "DQN's n_epochs on CartPole")
    ap.add_argument("--child", nargs=2, type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(*args.child, problem=args.problem)
        return
    high = 9 if args.quick or args.problem == "dqn" else 27
    for seed in (int(s) for s in args.seeds.split(",")):
        cont, rest = run(seed, high, False, args.problem), run(seed, high, True, args.problem)
        same = cont["trials"] == rest["trials"] and cont["best"] == rest["best"]
        print(json.dumps({"seed": seed, "continued": cont, "restarts": {k: v for k, v in rest.items() if k != "trials"}}))
        print(f"seed {seed}: {cont['evaluations']} evaluations; iterations fitted {cont['iterations']} continued vs "
              f"{rest['iterations']} with restarts = {cont['iterations'] / rest['iterations']:.3f}x (target <= 0.5); "
              f"seconds {cont['seconds']:.1f} vs {rest['seconds']:.1f} = {cont['seconds'] / rest['seconds']:.3f}x; "
              f"same trials, scores and best configuration {cont['best']}: {same}", flush=True)


if __name__ == "__main__":
    main()
