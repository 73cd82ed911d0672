"""Scaling past this machine, by simulation: trials that sleep, on 4-64 Dask worker processes.

    python benchmarks/bench_scaling_sim.py [--workers 4,8,16,32,64] [--seconds 0.5,5]
                                           [--tuners optuna,genetic,genetic_ss] [--spread 0] [--n-trials 500] [--quick]

Each trial is a real tuner trial on the project's own code path: the tuner asks for it, the TrialPool
(arlo_dag.tuners.trials) submits ``run_trial`` to a DaskExecutor, the worker learns a trivial block
through the shared store (key, miss, write) and evaluates it; only the block's stage does no work: it
sleeps ``--seconds``.  The script reports what the workers import (``torch`` in their modules, their
resident memory) after arlo_dag's own import chain (``arlo_dag.tuners.trials``: no torch, scikit-learn
or MushroomRL at import) and after a first trial: its environment (``stages.BaseCarOnHill``, as in
a real tuning) is a MushroomRL environment with MushroomRL spaces, whose import loads torch.

- TunerOptuna: TPE (constant liar), ``--n-trials`` trials, the journal storage in the run directory.
- TunerGenetic: ``n_agents`` = the number of workers (a generation fills the cluster), ``no_elitism``,
  every hyper-parameter mutated (prob_point_mutation 1.0: no duplicate agents, so no cache hits),
  generations until ``--n-trials`` trials.
- ``genetic_ss``: the same TunerGenetic with ``mode='steady_state'`` (an agent as soon as a worker frees).

``--spread S`` makes a trial's sleep depend on its configuration: ``seconds`` times a log-normal factor of
spread ``S`` and mean 1 (``scaling_sim_blocks.sleep_seconds``), as real trials' durations depend on their
hyper-parameters; the ideal throughput is then ``n_workers`` over the mean stage time of the trials run.

Throughput is trials per second over the whole ``tune()`` call (from the first ask to the return),
against the ideal ``n_workers / trial_seconds``.  The cluster is started once per size (workers up,
arlo_dag imported on each, then a warm-up tuning of one sleepless trial per worker, which pays each
worker's first key walk and first store write) and that start is reported apart.  Memory guard: a size is skipped,
with the estimate printed, when its workers (at the private memory, USS, of one worker measured on the
previous size: the shared libraries' pages are mapped once for all) would take more than
``--max-memory-fraction`` of the memory available now.  ``--max-run-seconds`` caps a run's trials at what
the ideal throughput finishes in that time (the summary shows the trials each run had).
"""

import argparse
import math
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

TARGETS = {(32, 5.0): 0.90, (32, 0.5): 0.75}  # fraction of ideal throughput, the scaling target

# arlo_dag is imported only inside functions: Dask spawns its workers by re-importing this script, and the
# point is to see what the trials themselves make a worker import.


def make_tuner(kind, seconds, n_workers, n_trials, run_dir, spread=0.0):
    from arlo_dag import LoadSameEnv, TunerGenetic, TunerOptuna
    from benchmarks.scaling_sim_blocks import sleep_block

    block, metric = sleep_block(seconds, spread)
    common = dict(block_to_opt=block, eval_metric=metric, input_loader=LoadSameEnv(obj_name="same", verbosity=0),
                  obj_name=f"sim_{kind}", n_holdout_seeds=0, create_heatmap=False, progress=False, verbosity=0,
                  run_dir=run_dir)
    if kind == "optuna":
        return TunerOptuna(sampler="TPE", n_trials=n_trials, **common)
    return TunerGenetic(n_agents=n_workers, n_generations=max(1, math.ceil(n_trials / n_workers)),
                        prob_point_mutation=1.0, tuning_mode="no_elitism",
                        mode="steady_state" if kind == "genetic_ss" else "generational", **common)


def _env():
    from stages import BaseCarOnHill  # a recipe only: the sleeping stage never builds it

    return BaseCarOnHill(obj_name="car_on_hill", verbosity=0)


def _warm():
    import arlo_dag.tuners.trials  # noqa: F401  (what unpickling the first trial imports)

    return os.getpid()


def _worker_state():
    import psutil

    mem = psutil.Process().memory_full_info()
    return {"rss": mem.rss, "uss": mem.uss, "torch": "torch" in sys.modules,
            "sklearn": "sklearn" in sys.modules}


def available_bytes():
    import psutil

    return psutil.virtual_memory().available


def run_size(n_workers, args, tmp, rss_estimate):
    """Start ``n_workers``, run every (seconds, tuner) row on them; ``rss_estimate`` is the private memory (USS:
    the shared libraries' pages, torch's among them, are mapped once for all workers) of one worker measured
    on the previous size, which the memory guard multiplies."""
    need = n_workers * rss_estimate
    avail = available_bytes()
    if rss_estimate and need > args.max_memory_fraction * avail:
        print(f"{n_workers:>3} workers: SKIPPED: {n_workers} x {rss_estimate / 2**20:.0f} MiB private = "
              f"{need / 2**30:.1f} GiB "
              f"> {args.max_memory_fraction:.0%} of the {avail / 2**30:.1f} GiB available")
        return [], rss_estimate
    from arlo_dag import DaskExecutor

    t = time.perf_counter()
    ex = DaskExecutor(n_workers=n_workers, memory_limit=args.memory_limit)
    rows = []
    try:
        ex.client.wait_for_workers(n_workers)
        bare = ex.client.run(_worker_state)
        ex.client.run(_warm)
        imported = ex.client.run(_worker_state)  # arlo_dag's own import chain, before any trial
        warm_up = time.perf_counter()
        run_one("genetic", 0.0, n_workers, args, tmp, ex, n_trials=n_workers, quiet=True)  # a first trial per worker
        warm_up = time.perf_counter() - warm_up
        start = time.perf_counter() - t
        warmed = ex.client.run(_worker_state)
        print(f"{n_workers:>3} workers: cluster start {start:.1f} s (incl. importing arlo_dag on every worker and a "
              f"warm-up tuning of one sleepless trial per worker: {warm_up:.1f} s); "
              f"worker RSS bare {max(s['rss'] for s in bare.values()) / 2**20:.0f} MiB, after importing "
              f"arlo_dag.tuners.trials {max(s['rss'] for s in imported.values()) / 2**20:.0f} MiB (torch on "
              f"{sum(s['torch'] for s in imported.values())}/{n_workers}), after the warm-up trial "
              f"{max(s['rss'] for s in warmed.values()) / 2**20:.0f} MiB (torch on "
              f"{sum(s['torch'] for s in warmed.values())}/{n_workers}, private "
              f"{max(s['uss'] for s in warmed.values()) / 2**20:.0f} MiB: the trial's environment, a MushroomRL "
              "one, imports MushroomRL and so torch)")
        for seconds in args.seconds:
            n_trials = args.n_trials
            if args.max_run_seconds:
                n_trials = min(n_trials, max(2 * n_workers, math.ceil(args.max_run_seconds * n_workers / seconds)))
            for kind in args.tuners:
                rows.append(run_one(kind, seconds, n_workers, args, tmp, ex, n_trials=n_trials))
        after = ex.client.run(_worker_state)
        rss_estimate = max(s["uss"] for s in after.values())
        for r in rows:
            r["worker_rss_mib"] = max(s["rss"] for s in after.values()) / 2**20
            r["worker_uss_mib"] = rss_estimate / 2**20
            r["torch_workers"] = sum(s["torch"] for s in after.values())
            r["cluster_start_s"] = start
    finally:
        ex.close()
    return rows, rss_estimate


def run_one(kind, seconds, n_workers, args, tmp, ex, n_trials=None, quiet=False):
    n_trials = n_trials or args.n_trials
    tag = f"{kind}_{n_workers}_{seconds:g}{'_warm' if quiet else ''}"
    from arlo_dag import Store

    spread = 0.0 if quiet else getattr(args, "spread", 0.0)
    tuner = make_tuner(kind, seconds, n_workers, n_trials, os.path.join(tmp, f"run_{tag}"), spread)
    store = Store(os.path.join(tmp, f"store_{tag}"))
    cpu, t = time.process_time(), time.perf_counter()
    tuner.tune(env=_env(), executor=ex, store=store)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    df = tuner.trials_dataframe()
    done = len(df)
    throughput = done / wall
    mean_trial = float(df["stage_seconds"].mean()) if spread else seconds  # spread: the trials' own durations
    ideal = n_workers / mean_trial if mean_trial else float("inf")
    busy = float(df["worker_seconds"].sum()) / (n_workers * wall)
    overhead = float((df["worker_seconds"] - (df["stage_seconds"] if spread else seconds)).clip(lower=0).median())
    row = {"tuner": kind, "workers": n_workers, "trial_s": seconds, "trials": done, "wall_s": wall,
           "throughput": throughput, "ideal": ideal, "efficiency": throughput / ideal, "busy": busy,
           "worker_overhead_s": overhead, "driver_cpu_ms_per_trial": 1000 * cpu / max(done, 1),
           "hits": int(df["cache_hits"].sum()), "failed": int((df["status"] != "complete").sum())}
    if quiet:
        return row
    print(f"    {kind:10s} {seconds:>4g} s trials{f' (spread {spread:g}: mean {mean_trial:.2f} s)' if spread else ''}: {done} trials in {wall:7.1f} s = {throughput:6.2f}/s vs ideal "
          f"{ideal:6.2f}/s: {row['efficiency']:6.1%}  (workers busy {busy:.0%}, per-trial overhead on the worker "
          f"{overhead * 1000:.0f} ms, driver CPU {row['driver_cpu_ms_per_trial']:.0f} ms/trial, hits {row['hits']}, "
          f"failed {row['failed']})")
    return row


def summary(rows):
    lines = ["| tuner | workers | trial s | trials | wall s | trials/s | ideal/s | % of ideal | target | met | "
             "worker RSS / private MiB | torch on workers |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        target = TARGETS.get((r["workers"], float(r["trial_s"])))
        met = "" if target is None else ("yes" if r["efficiency"] >= target else "**no**")
        lines.append(f"| {r['tuner']} | {r['workers']} | {r['trial_s']:g} | {r['trials']} | {r['wall_s']:.1f} | "
                     f"{r['throughput']:.2f} | {r['ideal']:.2f} | {r['efficiency']:.1%} | "
                     f"{'' if target is None else f'>= {target:.0%}'} | {met} | {r['worker_rss_mib']:.0f} / {r['worker_uss_mib']:.0f} | "
                     f"{r['torch_workers']}/{r['workers']} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="4,8,16,32,64")
    ap.add_argument("--seconds", default="0.5,5")
    ap.add_argument("--tuners", default="optuna,genetic", help="comma-separated: optuna, genetic, genetic_ss")
    ap.add_argument("--spread", type=float, default=0.0,
                    help="log-normal spread of the trials' durations around --seconds (0: all equal)")
    ap.add_argument("--n-trials", type=int, default=500)
    ap.add_argument("--quick", action="store_true", help="4 and 8 workers, 0.5 s trials, 24 trials: a smoke run")
    ap.add_argument("--max-memory-fraction", type=float, default=0.6,
                    help="skip a size whose workers' private memory would exceed this fraction of what is available")
    ap.add_argument("--memory-limit", default=None,
                    help="each worker's memory limit (DaskExecutor's memory_limit, e.g. 1GiB or 0 for none; default: "
                         "Dask's, the machine's memory over the workers: too little for 64 MushroomRL workers here)")
    ap.add_argument("--max-run-seconds", type=float, default=0,
                    help="cap a run's trials at what the ideal throughput finishes in this time (0: no cap; the "
                         "default 500 trials of 5 s on 4 workers are 625 s per tuner)")
    args = ap.parse_args(argv)
    if args.quick:
        args.workers, args.seconds, args.n_trials = "4,8", "0.5", min(args.n_trials, 24)
    args.workers = [int(w) for w in args.workers.split(",")]
    args.seconds = [float(s) for s in args.seconds.split(",")]
    args.tuners = [t.strip() for t in args.tuners.split(",")]
    rows, rss = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.workers:
            got, rss = run_size(n, args, tmp, rss)
            rows.extend(got)
    print()
    print(f"Scaling simulation: {args.n_trials} sleeping trials per run")
    print()
    print(summary(rows))
    return rows


if __name__ == "__main__":
    main()
