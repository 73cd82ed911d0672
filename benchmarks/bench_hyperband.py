"""Hyperband whose promotions continue, against the same brackets run with restarts.

    OMP_NUM_THREADS=1 python benchmarks/bench_hyperband.py [--seeds 0,1,2] [--quick]

``TunerOptuna(strategy="hyperband", eta=3, sampler="RANDOM")`` over FQI's ``n_iterations`` in [1, 27] (and
``n_estimators`` in [5, 15], ``min_samples_split`` in [2, 10]) on 3,000 random CarOnHill samples, evaluated
on 3 episodes, each run in a fresh Python process and store: once as the engine runs it (a promoted
configuration continues from its lower rung's budget point) and once with ``$ARLO_DAG_NO_CONTINUATION=1``
(every evaluation fits from scratch: Hyperband with restarts, as Ray Tune's and Optuna's schedulers
run it).  Per seed: FQI iterations fitted, the tuning's seconds, and whether both runs have the same
trials, scores and best configuration.  ``--quick``: n_iterations in [1, 9].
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


def child(seed, high):
    from arlo_dag import LoadSameEnv, TunerOptuna
    from arlo_dag.engine import continuation
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

    metric = car_on_hill_metric(3)
    pipe = tunable_offline_pipeline(metric, n_samples=3000, n_iterations=(1, 1, high), n_estimators=(10, 5, 15),
                                    min_samples_split=(2, 2, 10))
    with tempfile.TemporaryDirectory() as tmp:
        tuner = TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="hb",
                            strategy="hyperband", eta=3, sampler="RANDOM", seeder=seed, n_holdout_seeds=0,
                            run_dir=os.path.join(tmp, "run"), verbosity=0, progress=False, create_heatmap=False)
        before = continuation.points_offered()
        t = time.perf_counter()
        tuner.tune(env=car_on_hill_env(), store=os.path.join(tmp, "store"))
        seconds = time.perf_counter() - t
        df = tuner.trials_dataframe()
        params = sorted(c for c in df.columns if c.startswith("param:"))
        best = df.loc[df.eval_mean.idxmax()]
        print(json.dumps({"iterations": continuation.points_offered() - before, "seconds": seconds,
                          "evaluations": len(df), "budget_sum": int(df.budget.sum()),
                          "trials": [[int(v) for v in row] + [float(s)] for row, s in zip(df[params].values,
                                                                                          df.eval_mean)],
                          "best": [int(best[c]) for c in params], "best_score": float(best.eval_mean)}))


def run(seed, high, restarts):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("ARLO_DAG_POINT_EVERY", None)
    env.pop("ARLO_DAG_NO_CONTINUATION", None)
    if restarts:
        env["ARLO_DAG_NO_CONTINUATION"] = "1"
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", str(seed), str(high)], env=env,
                         capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated tuner seeds")
    ap.add_argument("--quick", action="store_true", help="n_iterations in [1, 9]")
    ap.add_argument("--child", nargs=2, type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(*args.child)
        return
    high = 9 if args.quick else 27
    for seed in (int(s) for s in args.seeds.split(",")):
        cont, rest = run(seed, high, False), run(seed, high, True)
        same = cont["trials"] == rest["trials"] and cont["best"] == rest["best"]
        print(json.dumps({"seed": seed, "continued": cont, "restarts": {k: v for k, v in rest.items() if k != "trials"}}))
        print(f"seed {seed}: {cont['evaluations']} evaluations; iterations fitted {cont['iterations']} continued vs "
              f"{rest['iterations']} with restarts = {cont['iterations'] / rest['iterations']:.3f}x (target <= 0.5); "
              f"seconds {cont['seconds']:.1f} vs {rest['seconds']:.1f} = {cont['seconds'] / rest['seconds']:.3f}x; "
              f"same trials, scores and best configuration {cont['best']}: {same}", flush=True)


if __name__ == "__main__":
    main()
