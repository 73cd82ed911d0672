"""Budget continuation x pruning: an online tuning over ``n_epochs`` with Optuna's
median pruner, with and without continuation.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_continuation_online.py [--quick] [--repeats 1] [--workers 2]

The problem (``bench_pruning.py``'s): GPOMDP (``StateStdGaussianPolicy``, linear approximator,
``AdaptiveOptimizer``) on a 1-d LQG (horizon 20, gamma 0.9), one fit per epoch of 20 episodes
(``--episodes``).  TunerOptuna (RANDOM sampler, 20 trials, LoadSameEnv, one tuning seed, no hold-out
seeds, no heatmap, DiscountedReward over 10 episodes batch) tunes ``n_epochs`` in [2, 16] and the step
size ``eps`` among three values (0.003, 0.03, 0.3): trials with the same ``eps`` are one budget family, so
a trial continues from the epochs an earlier trial of its ``eps`` trained (a pruned one's included), and
a poor ``eps`` is pruned early.  The pruner: ``MedianPruner(n_startup_trials=4, n_warmup_steps=2)``.
Run on a distributed LocalCluster of 2 worker processes (one thread each; ``--workers 0``: serially in
the driver), a fresh store and run directory per run.

Each mode runs in its own process: "with" is the engine's default, "without" sets
``$ARLO_DAG_NO_CONTINUATION=1`` (points neither stored nor read).  Recorded per mode: the tuning's
seconds (``tuner.tuning_seconds``), its CPU seconds (the driver's and the workers'), the epochs
trained (the training nodes' budget points offered: epochs actually run, not those read from the
store), the trials complete / pruned and the best score with its trial's parameters.

With the RANDOM sampler both modes draw the same 20 configurations; on 2 workers which trials run at
the same time (and so what the pruner has seen when a trial reports, and whether a trial finds its
family's points already stored) depends on timing, so pruning decisions, and then the best trial, may
differ between runs of either mode; ``--workers 0`` makes both deterministic.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from benchmarks.bench_pruning import _cpu_seconds, _warm_up  # noqa: E402  (the same probes, on the workers too)

SIZES = {"full": dict(n_trials=20, epoch_range=(2, 16), n_episodes=20, eval_episodes=10, startup=4, warmup=2),
         "quick": dict(n_trials=6, epoch_range=(1, 4), n_episodes=5, eval_episodes=3, startup=2, warmup=1)}
EPS = [0.003, 0.03, 0.3]


def make_tuner(cfg, run_dir):
    """The TunerOptuna of the module docstring and its environment."""
    import numpy as np
    import optuna

    import stages
    from arlo_dag import Categorical, DiscountedReward, Integer, LoadSameEnv, TunerOptuna

    metric = DiscountedReward("dr", n_episodes=cfg["eval_episodes"], batch=True, verbosity=0)
    block = stages.ModelGenerationMushroomOnlineGPOMDP(metric, "gpomdp", verbosity=0)
    low, high = cfg["epoch_range"]
    block.set_param_values(n_episodes=cfg["n_episodes"], n_episodes_per_fit=cfg["n_episodes"], n_epochs=low)
    params = block.get_params()
    params["eps"] = Categorical(hp_name="eps", current_actual_value=EPS[1], obj_name="eps_gpomdp",
                                possible_values=list(EPS), to_mutate=True)
    params["n_epochs"] = Integer(hp_name="n_epochs", current_actual_value=low, range_of_values=[low, high],
                                 to_mutate=True, obj_name="n_epochs_gpomdp")
    block.set_params(params)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=cfg["startup"], n_warmup_steps=cfg["warmup"])
    env = stages.LQG("lqg", R=0.1 * np.eye(1), max_pos=3.0, max_action=3.0, env_noise=0.01 * np.eye(1), horizon=20,
                     gamma=0.9, verbosity=0)
    tuner = TunerOptuna(block_to_opt=block, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="cont_online",
                        sampler="RANDOM", n_trials=cfg["n_trials"], n_holdout_seeds=0, run_dir=run_dir, verbosity=0,
                        progress=False, create_heatmap=False, pruner=pruner)
    return tuner, env


def _epochs_trained():
    """The training epochs this process ran (its training nodes' budget points offered)."""
    from arlo_dag.engine import continuation

    return continuation.points_offered("/train")


def _tune(cfg, tmp, ex):
    tuner, env = make_tuner(cfg, os.path.join(tmp, "run"))
    probes = (lambda f: sum(ex.client.run(f).values()) + f()) if ex is not None else (lambda f: f())
    cpu, epochs, t = probes(_cpu_seconds), probes(_epochs_trained), time.perf_counter()
    tuner.tune(env=env, store=os.path.join(tmp, "store"), executor=ex)
    wall = time.perf_counter() - t
    return tuner, {"seconds": tuner.tuning_seconds, "wall_seconds": wall, "cpu_seconds": probes(_cpu_seconds) - cpu,
                   "epochs": probes(_epochs_trained) - epochs}


def one_mode(size, workers):
    """Tune once in this process; print the figures as one JSON line."""
    from arlo_dag import DaskExecutor, Store

    cfg = SIZES[size]
    with tempfile.TemporaryDirectory() as tmp:
        if workers:
            with DaskExecutor(n_workers=workers) as ex:
                ex.client.wait_for_workers(workers, timeout=120)
                ex.client.run(_warm_up)  # the workers' imports are not counted (the same for both modes)
                tuner, out = _tune(cfg, tmp, ex)
        else:
            _warm_up()
            tuner, out = _tune(cfg, tmp, None)
        rows, best = tuner.trial_rows, tuner.best_trial
        out.update({
            "complete": sum(r["status"] == "complete" for r in rows), "pruned": sum(r["status"] == "pruned" for r in rows),
            "failed": sum(r["status"] == "failed" for r in rows), "best": best["eval_mean"], "best_trial": best["trial"],
            "best_eps": best["param:gpomdp.eps"], "best_n_epochs": int(best["param:gpomdp.n_epochs"]),
            "store_mb": Store(os.path.join(tmp, "store")).size() / 2**20,
            "trials": [(float(r["param:gpomdp.eps"]), int(r["param:gpomdp.n_epochs"]), r["status"], r["pruned_step"])
                       for r in rows]})
    print(json.dumps(out))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="6 trials of 1-4 epochs of 5 episodes (a smoke run)")
    ap.add_argument("--episodes", type=int, help="episodes per epoch (default 20; --quick: 5)")
    ap.add_argument("--workers", type=int, default=2, help="Dask worker processes (0: serially in the driver)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per mode (interleaved); medians reported")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    size = "quick" if args.quick else "full"
    if args.episodes:
        SIZES[size]["n_episodes"] = args.episodes
    if args.child:
        return one_mode(size, args.workers)
    runs = {"without": [], "with": []}
    for r in range(args.repeats):
        for mode in ("without", "with"):
            env = {k: v for k, v in os.environ.items() if k != "ARLO_DAG_NO_CONTINUATION"}
            if mode == "without":
                env["ARLO_DAG_NO_CONTINUATION"] = "1"
            cmd = [sys.executable, os.path.abspath(__file__), "--child", "--workers", str(args.workers),
                   "--episodes", str(SIZES[size]["n_episodes"])] + (["--quick"] if args.quick else [])
            done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, check=False)
            line = [x for x in done.stdout.splitlines() if x.startswith("{")]
            if done.returncode != 0 or not line:
                sys.exit(f"{mode} failed:\n{done.stderr[-3000:]}")
            res = json.loads(line[-1])
            runs[mode].append(res)
            print(f"run {r} {mode:>7}: {res['seconds']:.1f} s ({res['cpu_seconds']:.1f} s CPU), {res['epochs']} epochs "
                  f"trained, {res['complete']} complete / {res['pruned']} pruned, best {res['best']:.4f} (trial "
                  f"{res['best_trial']}, eps {res['best_eps']}, n_epochs {res['best_n_epochs']}), store "
                  f"{res['store_mb']:.1f} MiB; trials {res['trials']}", flush=True)

    def med(mode, key):
        xs = sorted(x[key] for x in runs[mode])
        return xs[len(xs) // 2]

    ratios = {k: med("with", k) / med("without", k) for k in ("epochs", "seconds", "cpu_seconds")}
    same = sum(a["best"] == b["best"] for a, b in zip(runs["with"], runs["without"]))
    print(f"with / without (medians of {args.repeats}): epochs {ratios['epochs']:.3f}x, seconds {ratios['seconds']:.3f}x "
          f"({med('without', 'seconds'):.1f} -> {med('with', 'seconds'):.1f} s), CPU seconds {ratios['cpu_seconds']:.3f}x "
          f"({med('without', 'cpu_seconds'):.1f} -> {med('with', 'cpu_seconds'):.1f} s); best score equal in {same} of "
          f"{args.repeats} repeat(s)")


if __name__ == "__main__":
    main()
