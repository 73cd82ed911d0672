"""TunerGenetic, generational against steady-state, on real FQI trials, 1 and 2 Dask workers.

    OMP_NUM_THREADS=1 python benchmarks/bench_genetic_modes.py [--seeds 1,2,3] [--workers 1,2] [--n-agents 4]
                                                               [--n-generations 4] [--n-samples 5000]

Each run tunes an offline CarOnHill pipeline (random data -> FQI with extra-trees, ``n_iterations`` and
``n_estimators`` tuned: trials of unequal cost) with ``TunerGenetic(mode=...)`` on a fresh
``DaskExecutor(n_workers=W)`` and a fresh store, so every run fits the same kind of work from scratch
(the dataset once per run).  Both modes run the same number of trials (``n_agents`` first mutations, then
``n_agents - 1`` per generation).  Printed per run: wall time of ``tune()`` (the cluster's start apart),
trials per minute, the trials' worker seconds (the work done: the modes and worker counts breed other
trials), the workers' busy share and the best score; then, per mode and seed, the 1 -> 2 workers
speed-up in trials per minute.
"""

import argparse
import os
import statistics
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def run(mode, workers, seed, args, tmp):
    """``{wall, trials, per_min, busy, best}`` of one tuning."""
    from arlo_dag import DaskExecutor, LoadSameEnv, Store, TunerGenetic
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

    metric = car_on_hill_metric(5)
    pipe = tunable_offline_pipeline(metric, n_samples=args.n_samples, n_iterations=(10, 5, 20),
                                    n_estimators=(20, 10, 50))
    tag = f"{mode}_{workers}_{seed}"
    tuner = TunerGenetic(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name=tag,
                         n_agents=args.n_agents, n_generations=args.n_generations, prob_point_mutation=0.7,
                         seeder=seed, mode=mode, n_holdout_seeds=0, create_heatmap=False, progress=False,
                         verbosity=0, run_dir=os.path.join(tmp, "runs", tag))
    with DaskExecutor(n_workers=workers) as ex:
        ex.client.wait_for_workers(workers)
        t = time.perf_counter()
        _, best = tuner.tune(env=car_on_hill_env(), executor=ex, store=Store(os.path.join(tmp, f"store_{tag}")))
        wall = time.perf_counter() - t
    df = tuner.trials_dataframe()
    work = float(df["worker_seconds"].sum())
    return {"wall": wall, "trials": len(df), "per_min": 60 * len(df) / wall, "busy": work / (workers * wall),
            "work": work, "best": best}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--modes", default="generational,steady_state")
    ap.add_argument("--n-agents", type=int, default=4)
    ap.add_argument("--n-generations", type=int, default=4)
    ap.add_argument("--n-samples", type=int, default=5000)
    args = ap.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix="arlo_genetic_modes_")
    results = {}
    for seed in [int(s) for s in args.seeds.split(",")]:
        for mode in args.modes.split(","):
            for workers in [int(w) for w in args.workers.split(",")]:
                r = run(mode, workers, seed, args, tmp)
                results[(mode, workers, seed)] = r
                print(f"{mode:13s} workers {workers}  seed {seed}: {r['trials']} trials in {r['wall']:6.1f} s = "
                      f"{r['per_min']:5.1f}/min, worker seconds {r['work']:.1f}, workers busy {r['busy']:.0%}, best "
                      f"{r['best']:.4g}", flush=True)
    print("\n| mode | seed | 1 worker trials/min | 2 workers trials/min | speed-up | best 1 / 2 workers |")
    print("| --- | --- | --- | --- | --- | --- |")
    for (mode, workers, seed), r in sorted(results.items()):
        two = results.get((mode, 2, seed))
        if workers == 1 and two is not None:
            print(f"| {mode} | {seed} | {r['per_min']:.1f} | {two['per_min']:.1f} | {two['per_min'] / r['per_min']:.2f} x "
                  f"| {r['best']:.4g} / {two['best']:.4g} |")
    speedups = [results[(m, 2, s)]["per_min"] / r["per_min"] for (m, w, s), r in results.items()
                if w == 1 and (m, 2, s) in results]
    if speedups:
        print(f"\nmedian speed-up 1 -> 2 workers over all modes and seeds: {statistics.median(speedups):.2f} x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
