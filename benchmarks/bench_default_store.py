"""What the default cold run leaves in the store: ``python -m arlo_dag run`` in a fresh folder, then again.

    OMP_NUM_THREADS=1 python benchmarks/bench_default_store.py [--root DIR] [--keep]

Runs the built-in default pipeline (``pipelines/default.py``: 50,000 random CarOnHill samples, FQI with 50
extra-trees for 20 iterations) as a new user would, in a fresh temporary folder (or ``--root DIR``, a tree
whose ``arlo_dag`` is imported instead of this one's: how the figures before a change are measured), and
prints, as one JSON line and readable lines: the cold run's wall seconds, the store's size in MiB
(``.arlo_cache``, every file under it), what the budget points take (entries whose manifest names a
continuation) and how many there are, the evaluation as ``results.json`` records it (every digit), and
whether the rerun reported every stage as a cache hit.  The target: the store <= 200 MiB, the same
evaluation as before to the last digit, every stage a hit on the rerun.
"""

import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TARGET_MIB = 200


def _run(root, cwd, env):
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "arlo_dag", "run"], cwd=cwd, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if out.returncode != 0:
        raise RuntimeError(f"`python -m arlo_dag run` failed ({out.returncode}):\n{out.stderr[-3000:]}")
    latest = sorted(glob.glob(os.path.join(cwd, "runs", "*", "results.json")), key=os.path.getmtime)[-1]
    with open(latest) as fh:
        return seconds, json.load(fh), out.stdout


def _sizes(cache):
    """``(all bytes, bytes of budget point entries, number of point entries)`` under ``cache``."""
    total = 0
    for folder, _dirs, files in os.walk(cache):
        total += sum(os.path.getsize(os.path.join(folder, f)) for f in files)
    point_bytes = n_points = 0
    for manifest in glob.glob(os.path.join(cache, "**", "manifest.json"), recursive=True):
        try:
            with open(manifest) as fh:
                meta = json.load(fh).get("meta") or {}
        except (OSError, ValueError):
            continue
        if "continuation" in meta:
            folder = os.path.dirname(manifest)
            n_points += 1
            point_bytes += sum(os.path.getsize(os.path.join(folder, f)) for f in os.listdir(folder))
    return total, point_bytes, n_points


def _evaluation(results):
    """The run's final evaluation as ``results.json`` records it (the last pipeline's)."""
    return results["runs"][-1]["evaluation"]


def _stages(results):
    return [stage for run in results["runs"] for stage in run["stages"]]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=ROOT, help="the source tree to run (default: this one)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary folder (its path is printed)")
    args = ap.parse_args(argv)
    env = {**os.environ, "PYTHONPATH": os.path.abspath(args.root) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    for var in ("ARLO_DAG_CACHE", "ARLO_DAG_POINT_EVERY", "ARLO_DAG_NO_CONTINUATION"):
        env.pop(var, None)
    tmp = tempfile.mkdtemp(prefix="arlo_default_store_")
    try:
        cold_s, cold, _ = _run(args.root, tmp, env)
        total, point_bytes, n_points = _sizes(os.path.join(tmp, ".arlo_cache"))
        warm_s, warm, _ = _run(args.root, tmp, env)
        statuses = [s.get("status") for s in _stages(warm)]
        figures = {"cold_seconds": round(cold_s, 1), "store_mib": round(total / 2**20, 1),
                   "points_mib": round(point_bytes / 2**20, 2), "n_points": n_points,
                   "evaluation": _evaluation(cold), "rerun_seconds": round(warm_s, 1),
                   "rerun_statuses": statuses, "rerun_all_hits": bool(statuses) and set(statuses) == {"hit"},
                   "rerun_same_evaluation": _evaluation(warm) == _evaluation(cold)}
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    print(json.dumps(figures))
    print(f"cold run {figures['cold_seconds']} s: store {figures['store_mib']} MiB (target <= {TARGET_MIB}), of which "
          f"{n_points} budget points {figures['points_mib']} MiB; evaluation {figures['evaluation']}")
    print(f"rerun {figures['rerun_seconds']} s: every stage a hit: {figures['rerun_all_hits']} {statuses}; same "
          f"evaluation: {figures['rerun_same_evaluation']}")


if __name__ == "__main__":
    main()
