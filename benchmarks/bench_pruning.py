"""Pruning: an online tuning on two Dask workers, with and without Optuna's median pruner.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_pruning.py [--quick] [--sampler RANDOM] [--repeats 1]

The problem: GPOMDP (``StateStdGaussianPolicy``, linear approximator, ``AdaptiveOptimizer``) on a 1-d LQG
(horizon 20, gamma 0.9), ``n_epochs`` 10 of 50 episodes (``--episodes``; one fit per epoch), its step size
``eps`` tuned on a log scale in [1e-4, 1] by TunerOptuna (24 trials, LoadSameEnv, one tuning seed, no hold-out seeds,
no heatmap), DiscountedReward over 10 episodes (batch) as the objective, on a distributed LocalCluster
of 2 worker processes (one thread each), a fresh store and run directory per run.

The modes: ``none`` (no pruner) and ``median`` (``MedianPruner(n_startup_trials=5, n_warmup_steps=3)``,
rl-zoo's choice).  With the default RANDOM sampler both modes try the same 24 configurations (the
sampler's draws do not depend on the results), so the only difference is the pruning; ``--sampler TPE``
lets the search itself react to the pruned trials.  Each mode runs in its own process (both pay the
same imports and cluster start, which are not counted): recorded are the tuning's seconds (the driver
loop, ``tuner.tuning_seconds``), its CPU seconds (the driver's and both workers', the steadier figure on
a loaded machine), the workers' seconds summed over trials, the epochs trained, the
trials complete / pruned, and the best score with its trial and ``eps``.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

SIZES = {"full": dict(n_trials=24, n_epochs=10, n_episodes=50, eval_episodes=10, startup=5, warmup=3),
         "quick": dict(n_trials=8, n_epochs=4, n_episodes=10, eval_episodes=5, startup=2, warmup=1)}


def make_tuner(cfg, mode, sampler, run_dir):
    import numpy as np
    import optuna

    import stages
    from arlo_dag import DiscountedReward, LoadSameEnv, Real, TunerOptuna

    metric = DiscountedReward("dr", n_episodes=cfg["eval_episodes"], batch=True, verbosity=0)
    block = stages.ModelGenerationMushroomOnlineGPOMDP(metric, "gpomdp", verbosity=0)
    block.set_param_values(n_episodes=cfg["n_episodes"], n_episodes_per_fit=cfg["n_episodes"], n_epochs=cfg["n_epochs"])
    params = block.get_params()
    params["eps"] = Real(hp_name="eps", current_actual_value=0.01, obj_name="eps_gpomdp", range_of_values=[1e-4, 1.0],
                         log=True, to_mutate=True)
    block.set_params(params)
    pruner = None if mode == "none" else optuna.pruners.MedianPruner(n_startup_trials=cfg["startup"],
                                                                     n_warmup_steps=cfg["warmup"])
    env = stages.LQG("lqg", R=0.1 * np.eye(1), max_pos=3.0, max_action=3.0, env_noise=0.01 * np.eye(1), horizon=20,
                     gamma=0.9, verbosity=0)
    tuner = TunerOptuna(block_to_opt=block, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name=f"prune_{mode}",
                        sampler=sampler, n_trials=cfg["n_trials"], n_holdout_seeds=0, run_dir=run_dir, verbosity=0,
                        progress=False, create_heatmap=False, pruner=pruner)
    return tuner, env


def _warm_up():
    import optuna  # noqa: F401

    import arlo_dag.tuners  # noqa: F401
    import stages  # noqa: F401


def _cpu_seconds():
    """User + system CPU seconds of this process so far (a worker's, when run there)."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def one_mode(size, mode, sampler):
    """Run one tuning in this process; print its figures as one JSON line."""
    from arlo_dag import DaskExecutor

    cfg = SIZES[size]
    with tempfile.TemporaryDirectory() as tmp, DaskExecutor(n_workers=2) as ex:
        ex.client.wait_for_workers(2, timeout=120)
        ex.client.run(_warm_up)  # the workers' imports are not counted (the same for both modes)
        tuner, env = make_tuner(cfg, mode, sampler, os.path.join(tmp, "run"))
        before = sum(ex.client.run(_cpu_seconds).values()) + _cpu_seconds()
        tuner.tune(env=env, store=os.path.join(tmp, "store"), executor=ex)
        cpu = sum(ex.client.run(_cpu_seconds).values()) + _cpu_seconds() - before
        rows = tuner.trial_rows
        best = tuner.best_trial
        out = {"mode": mode, "sampler": sampler, "seconds": tuner.tuning_seconds, "cpu_seconds": cpu,
               "worker_seconds": sum(r["worker_seconds"] for r in rows),
               "epochs": sum(cfg["n_epochs"] if r["status"] == "complete" else (r["pruned_step"] or 0) for r in rows),
               "complete": sum(r["status"] == "complete" for r in rows),
               "pruned": sum(r["status"] == "pruned" for r in rows),
               "failed": sum(r["status"] == "failed" for r in rows),
               "best": best["eval_mean"], "best_trial": best["trial"], "best_eps": best["param:gpomdp.eps"],
               "workers": len({r["worker"] for r in rows}),
               "per_trial": [(r["status"], r["pruned_step"], round(r["worker_seconds"], 2)) for r in rows]}
    print(json.dumps(out))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 trials of 4 epochs (a smoke run)")
    ap.add_argument("--sampler", default="RANDOM", choices=("RANDOM", "TPE"))
    ap.add_argument("--episodes", type=int, help="episodes per epoch (default 50; --quick: 10)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per mode (alternating), the median is reported")
    ap.add_argument("--mode", choices=("none", "median"), help=argparse.SUPPRESS)  # one mode, in this process
    args = ap.parse_args()
    size = "quick" if args.quick else "full"
    if args.episodes:
        SIZES[size]["n_episodes"] = args.episodes
    if args.mode:
        return one_mode(size, args.mode, args.sampler)
    results = {"none": [], "median": []}
    for _ in range(args.repeats):
        for mode in ("none", "median"):
            cmd = [sys.executable, os.path.abspath(__file__), "--mode", mode, "--sampler", args.sampler,
                   "--episodes", str(SIZES[size]["n_episodes"])] + (["--quick"] if args.quick else [])
            done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
            line = [x for x in done.stdout.splitlines() if x.startswith("{")]
            if done.returncode != 0 or not line:
                sys.exit(f"{mode} failed:\n{done.stderr[-3000:]}")
            results[mode].append(json.loads(line[-1]))
            print(line[-1], flush=True)

    cfg = SIZES[size]
    print(f"\n{args.sampler}, {cfg['n_trials']} trials x {cfg['n_epochs']} epochs of {cfg['n_episodes']} episodes, "
          f"2 workers, {args.repeats} repeat(s), each mode in its own process (loaded machine)\n")
    print("| repeat | mode | tuning s | CPU s | worker s | epochs trained | complete / pruned | best score (trial, eps) |")
    print("|---|---|---|---|---|---|---|---|")
    for k in range(args.repeats):
        for mode in ("none", "median"):
            r = results[mode][k]
            print(f"| {k + 1} | {mode} | {r['seconds']:.1f} | {r['cpu_seconds']:.1f} | {r['worker_seconds']:.1f} | "
                  f"{r['epochs']} | "
                  f"{r['complete']} / {r['pruned']} | {r['best']:.4f} ({r['best_trial']}, {r['best_eps']:.3g}) |")
    ratios = sorted(m["seconds"] / n["seconds"] for n, m in zip(results["none"], results["median"]))
    cpus = sorted(m["cpu_seconds"] / n["cpu_seconds"] for n, m in zip(results["none"], results["median"]))
    epochs = sorted(m["epochs"] / n["epochs"] for n, m in zip(results["none"], results["median"]))
    equal = sum(m["best"] == n["best"] for n, m in zip(results["none"], results["median"]))
    # the reporter's own cost: worker seconds of the trials that completed in both modes (RANDOM: the same ones),
    # leaving out trials 0 and 1 (the first on each worker pays its first key walk)
    both = [(n, m) for nr, mr in zip(results["none"], results["median"])
            for i, (n, m) in enumerate(zip(nr["per_trial"], mr["per_trial"])) if i >= 2 and n[0] == m[0] == "complete"]
    overhead = sum(m[2] for _, m in both) / max(sum(n[2] for n, _ in both), 1e-9)
    print(f"\npruning: {', '.join(f'{x:.2f}' for x in ratios)}x the tuning seconds, "
          f"{', '.join(f'{x:.2f}' for x in cpus)}x the CPU seconds (per repeat, sorted), "
          f"{', '.join(f'{x:.2f}' for x in epochs)}x the epochs; best score equal in {equal} of {args.repeats} "
          f"repeat(s); a trial complete in both modes took {overhead:.2f}x the worker seconds with the reporter")


if __name__ == "__main__":
    main()
