"""A genetic tuning on 2 Dask workers under a store size cap: does it finish, with every trial, and with the
store at most the cap plus one entry?

    python benchmarks/bench_store_cap.py [--cap 100MiB] [--workers 2] [--uncapped] [--keep DIR] [--set NAME=VALUE ...]

Runs ``python -m arlo_dag run pipelines/tune_genetic.py --workers 2 --cache-max-size CAP --set ...`` (6 agents x
4 generations of FQI on CarOnHill, each trial's FQI storing a budget point per iteration; by default with
``fqi.n_estimators=20:60`` and ``fqi.min_samples_split=2:4``, larger forests than the file's, so that the store
would outgrow a 100 MiB cap: about 2.5x the file's stock tuning, see ``--uncapped``) in a fresh store,
while this process samples the bytes under the store's ``entries/`` every 0.2 s.  Then it prints: the
trials and how many failed, the largest store size seen during the run and at its end (entries' files
as ``du`` would count them, without block rounding, and as the cap counts them: with the plan records
and observed index), the largest entry, the entries evicted and not stored.  ``--uncapped`` runs the same
tuning with ``--cache-max-size 0`` first, for the size the store reaches without a cap.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

DEFAULT_SETS = ("fqi.n_estimators=20:60", "fqi.min_samples_split=2:4")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _bytes_under(path):
    total = 0
    for d, _, files in os.walk(path):
        for f in files:
            try:
                total += os.path.getsize(os.path.join(d, f))
            except OSError:
                pass
    return total


def run(cap, workers, where, sets=()):
    """One tuning through the CLI; returns a dict of figures."""
    from arlo_dag.engine import store_cap
    from arlo_dag.engine.cache import Store

    cache, run_dir = os.path.join(where, "cache"), os.path.join(where, "run")
    peak, done = [0], threading.Event()

    def sample():
        while not done.is_set():
            peak[0] = max(peak[0], _bytes_under(os.path.join(cache, "entries")))
            time.sleep(0.2)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "arlo_dag", "run", os.path.join(ROOT, "pipelines", "tune_genetic.py"),
                           "--workers", str(workers), "--cache-dir", cache, "--cache-max-size", str(cap),
                           "--run-dir", run_dir, "--no-progress", "--verbosity", "0",
                           *(a for s in sets for a in ("--set", s))],
                          cwd=ROOT, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": ROOT})
    wall = time.perf_counter() - t
    done.set()
    sampler.join()
    if proc.returncode != 0:
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
        raise SystemExit(f"the tuning failed (exit {proc.returncode})")
    with open(os.path.join(run_dir, "results.json")) as fh:
        results = json.load(fh)
    import pandas as pd

    trials = pd.read_csv(os.path.join(results["tuner_dir"], "trials.csv"))
    store = Store(cache, max_size=cap)
    inv = store_cap.scan(store)
    return {"cap": store.max_size, "wall_s": wall, "trials": len(trials),
            "failed": int((trials.status != "complete").sum()), "peak_entries_bytes": peak[0],
            "end_entries_bytes": _bytes_under(os.path.join(cache, "entries")), "end_cap_bytes": inv.total,
            "largest_entry": max((e.size for e in inv.entries), default=0), "entries": len(inv.entries),
            "by_kind": {k: v[1] for k, v in inv.by_kind().items()},
            "evicted_at_end": results.get("store", {}).get("evicted"),
            "not_stored": len(results.get("store", {}).get("not_stored", [])),
            "best": results.get("tuning", {}).get("best_eval_mean")}


def _mib(n):
    return f"{n / 2**20:.1f} MiB"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cap", default="100MiB")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--uncapped", action="store_true", help="also run without a cap first")
    ap.add_argument("--keep", default=None, help="a folder to keep the stores in (default: a temporary one)")
    ap.add_argument("--set", action="append", default=None, metavar="NAME=VALUE",
                    help="the CLI's --set (default: fqi.n_estimators=20:60, fqi.min_samples_split=2:4)")
    args = ap.parse_args(argv)
    where = args.keep or tempfile.mkdtemp(prefix="bench_store_cap_")
    rows = []
    try:
        for cap in (["0"] if args.uncapped else []) + [args.cap]:
            sub = os.path.join(where, f"cap_{cap}")
            shutil.rmtree(sub, ignore_errors=True)
            os.makedirs(sub)
            rows.append((cap, run(cap, args.workers, sub, args.set or DEFAULT_SETS)))
    finally:
        if args.keep is None:
            shutil.rmtree(where, ignore_errors=True)
    for cap, r in rows:
        print(f"\n== --cache-max-size {cap} ({'no cap' if not r['cap'] else _mib(r['cap'])}), "
              f"{args.workers} Dask workers, {r['wall_s']:.0f} s")
        print(f"trials {r['trials']}, not complete {r['failed']}, best {r['best']}")
        print(f"store during the run (entries' files, sampled every 0.2 s): peak {_mib(r['peak_entries_bytes'])}")
        print(f"store at the end: entries' files {_mib(r['end_entries_bytes'])}, as the cap counts "
              f"{_mib(r['end_cap_bytes'])} in {r['entries']} entries; largest entry {_mib(r['largest_entry'])}")
        if r["cap"]:
            ok = r["end_cap_bytes"] <= r["cap"] + r["largest_entry"]
            print(f"at the end <= cap + one entry ({_mib(r['cap'] + r['largest_entry'])}): {ok}")
        print("by kind: " + ", ".join(f"{k} {_mib(v)}" for k, v in r["by_kind"].items()))
        print(f"evicted by the final check: {r['evicted_at_end']}; entries not stored: {r['not_stored']}")


if __name__ == "__main__":
    main()
