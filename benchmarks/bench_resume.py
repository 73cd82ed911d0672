"""A seeded TPE tuning killed and resumed: does it repeat finished configurations, and does it find the
uninterrupted tuning's best?

    OMP_NUM_THREADS=1 python benchmarks/bench_resume.py [--trials 10] [--kill-after 4]

Runs, each in a fresh Python process and a fresh store: the tuning uninterrupted (``TunerOptuna``, TPE,
seeder 2, ``--trials`` trials of FQI on 10,000 random CarOnHill samples, three hyper-parameters tuned), then
the same tuning killed with SIGKILL once its trial table has ``--kill-after`` rows and started again with
the same command.  Prints, for the resumed one: the trials run by each call, the completed
configurations that repeat an earlier one (the target: none), whether its configurations are the
uninterrupted run's, and both best values (the target: the same).
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SCRIPT = textwrap.dedent("""
    import sys, json
    sys.path.insert(0, {root!r})
    from arlo_dag import LoadSameEnv, TunerOptuna
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline
    metric = car_on_hill_metric(3)
    pipe = tunable_offline_pipeline(metric, n_samples=10000, n_iterations=(12, 5, 20), n_estimators=(10, 5, 20))
    tuner = TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="resume",
                        n_trials={trials}, n_holdout_seeds=0, run_dir={run!r}, verbosity=0, progress=False,
                        create_heatmap=False, seeder=2)
    tuner.tune(env=car_on_hill_env(), store={store!r})
    df = tuner.trials_dataframe()
    df = df[df.status == "complete"].sort_values("trial")
    cols = sorted(c for c in df.columns if c.startswith("param:"))
    print(json.dumps({{"run_this_call": tuner.n_trials_run, "configs": [[int(v) for v in row] for row in df[cols].values],
                      "best": float(df.eval_mean.max())}}))
""")


def _script(where, trials):
    path = os.path.join(where, "tune.py")
    with open(path, "w") as fh:
        fh.write(SCRIPT.format(root=ROOT, run=os.path.join(where, "run"), store=os.path.join(where, "store"),
                               trials=trials))
    return path


def _last_json(text):
    return json.loads(text.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--kill-after", type=int, default=4, help="rows in the trial table when the run is killed")
    args = ap.parse_args(argv)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        straight_dir, resumed_dir = os.path.join(tmp, "straight"), os.path.join(tmp, "resumed")
        os.makedirs(straight_dir)
        os.makedirs(resumed_dir)
        t = time.perf_counter()
        straight = _last_json(subprocess.run([sys.executable, _script(straight_dir, args.trials)], env=env,
                                             capture_output=True, text=True, check=True).stdout)
        straight_s = time.perf_counter() - t
        script = _script(resumed_dir, args.trials)
        proc = subprocess.Popen([sys.executable, script], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        table = os.path.join(resumed_dir, "run", "trials.jsonl")
        while proc.poll() is None:
            if os.path.exists(table) and sum(1 for _ in open(table)) >= args.kill_after:
                os.kill(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.02)
        proc.wait()
        rows_at_kill = sum(1 for _ in open(table)) if os.path.exists(table) else 0
        t = time.perf_counter()
        resumed = _last_json(subprocess.run([sys.executable, script], env=env, capture_output=True, text=True,
                                            check=True).stdout)
        resumed_s = time.perf_counter() - t
    configs = [tuple(c) for c in resumed["configs"]]
    repeats = len(configs) - len(set(configs))
    figures = {"trials": args.trials, "rows_at_kill": rows_at_kill, "resumed_call_ran": resumed["run_this_call"],
               "completed": len(configs), "repeated_configurations": repeats,
               "same_configurations_as_uninterrupted": sorted(configs) == sorted(tuple(c) for c in straight["configs"]),
               "best_uninterrupted": straight["best"], "best_resumed": resumed["best"],
               "same_best": straight["best"] == resumed["best"], "uninterrupted_s": round(straight_s, 1),
               "resumed_call_s": round(resumed_s, 1)}
    print(json.dumps(figures))
    print(f"killed with {rows_at_kill} rows in the table; the resumed call ran {resumed['run_this_call']} trials; "
          f"{repeats} of {len(configs)} completed configurations repeat an earlier one (target 0); the same "
          f"configurations as uninterrupted: {figures['same_configurations_as_uninterrupted']}; best "
          f"{straight['best']:.6f} uninterrupted vs {resumed['best']:.6f} resumed (same: {figures['same_best']})")


if __name__ == "__main__":
    main()
