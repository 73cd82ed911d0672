"""Start-up of ``python -m arlo_dag`` as whole processes, and a Dask worker's memory, against the targets.

    OMP_NUM_THREADS=1 python benchmarks/bench_startup.py [--repeats 5] [--cache-dir DIR] [--no-worker]

Times, as the median of ``--repeats`` runs of a fresh interpreter each: ``--help``, ``--version``,
``cache ls`` (of the cache below) and a fully cached default ``run`` (the built-in CarOnHill
pipeline; the cache is filled by one untimed run first, which takes about a minute cold).  Each
timed run must report every stage from the cache, else the script says so.  For context it also
times ``python -c pass``, ``python -c 'import torch'`` and importing the default pipeline file alone
(its CarOnHill subclasses MushroomRL's, whose package import loads torch and scikit-learn: a cached
run of that file cannot avoid them).

Then (unless ``--no-worker``) one Dask worker process (``DaskExecutor(n_workers=1)``): its resident
memory (RSS) bare, after importing what unpickling a trial imports (``arlo_dag.tuners.trials``), i.e.
before its first trial, and after receiving a default-pipeline trial's inputs (the CarOnHill
environment: MushroomRL).
"""

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TARGETS = {"--help": 0.5, "cache ls": 1.0, "--version": None, "cached default run": 1.5}
WORKER_RSS_TARGET_MIB = 200  # before the first trial


def _cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _timed(argv, cwd, env):
    """``(wall seconds, CPU seconds of the child, stdout)`` of one run."""
    cpu, start = _cpu(), time.perf_counter()
    out = subprocess.run(argv, capture_output=True, text=True, cwd=cwd, env=env)
    seconds, cpu = time.perf_counter() - start, _cpu() - cpu
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({out.returncode}):\n{out.stderr[-2000:]}")
    return seconds, cpu, out.stdout


def _median(argv, repeats, cwd, env, check=None):
    """Medians of wall and CPU time over ``repeats`` runs, the fastest wall time, and how many runs failed
    ``check`` (their stdout)."""
    walls, cpus, bad = [], [], 0
    for _ in range(repeats):
        seconds, cpu, stdout = _timed(argv, cwd, env)
        walls.append(seconds)
        cpus.append(cpu)
        if check is not None and not check(stdout):
            bad += 1
    return statistics.median(walls), statistics.median(cpus), min(walls), bad


def _rss():
    import psutil

    return psutil.Process().memory_info().rss


def _import_trials():
    import arlo_dag.tuners.trials  # noqa: F401  (what unpickling a trial imports)

    return sorted(m for m in ("torch", "sklearn", "mushroom_rl", "xgboost", "catboost") if m in sys.modules)


def _holds(spec):
    """A task receiving a trial's environment (unpickled on the worker: the CarOnHill class, MushroomRL)."""
    return type(spec).__name__


def worker_memory():
    """``{bare, imported, with_env}`` RSS in MiB of one fresh Dask worker, and the heavy modules it had loaded."""
    sys.path.insert(0, ROOT)
    from arlo_dag import DaskExecutor, EnvSpec

    ex = DaskExecutor(n_workers=1)
    try:
        client = ex.client
        client.wait_for_workers(1)
        bare = max(client.run(_rss).values())
        heavy = next(iter(client.run(_import_trials).values()))
        imported = max(client.run(_rss).values())
        from stages import BaseCarOnHill

        client.submit(_holds, EnvSpec.snapshot(BaseCarOnHill(obj_name="car_on_hill", verbosity=0)),
                      pure=False).result()
        with_env = max(client.run(_rss).values())
    finally:
        ex.close()
    return {"bare": bare / 2**20, "imported": imported / 2**20, "with_env": with_env / 2**20, "heavy": heavy}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cache-dir", default=None, help="default: a fresh temporary directory (filled cold)")
    parser.add_argument("--no-worker", action="store_true", help="skip the worker memory measure")
    args = parser.parse_args(argv)
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    work = tempfile.mkdtemp(prefix="arlo_startup_")
    cache = args.cache_dir or os.path.join(work, "cache")
    py = sys.executable
    run = [py, "-m", "arlo_dag", "run", "--cache-dir", cache, "--run-dir", os.path.join(work, "run"), "--no-progress"]
    fill = _timed(run, work, env)[0]
    print(f"fill run (untimed in the table): {fill:.1f} s")

    def all_hits(stdout):
        counts = re.findall(r"(\d+)/(\d+) stages from the cache", stdout)
        return bool(counts) and all(a == b for a, b in counts)

    rows = []
    for name, cmd, check in (("--help", [py, "-m", "arlo_dag", "--help"], None),
                             ("--version", [py, "-m", "arlo_dag", "--version"], None),
                             ("cache ls", [py, "-m", "arlo_dag", "cache", "ls", "--cache-dir", cache], None),
                             ("cached default run", run, all_hits)):
        rows.append((name, *_median(cmd, args.repeats, work, env, check)))
    for name, cmd in (("python -c pass", [py, "-c", "pass"]), ("python -c 'import torch'", [py, "-c", "import torch"]),
                      ("import the default file", [py, "-c", "import pipelines.default"])):
        rows.append((name, *_median(cmd, args.repeats, ROOT, env)[:3], "context"))
    print(f"\nwhole processes, median of {args.repeats}: wall (fastest), CPU (user+sys of the process; on a loaded "
          "machine the better guide to a quiet wall time)")
    for name, wall, cpu, best, bad in rows:
        target = TARGETS.get(name)
        verdict = "" if target is None else f"  target < {target:.1f} s: wall {'yes' if wall < target else 'NO'}, " \
                                            f"CPU {'yes' if cpu < target else 'NO'}"
        note = "  (context)" if bad == "context" else (f"  ({bad} runs were not all cache hits!)" if bad else "")
        print(f"  {name:<26} wall {wall:6.3f} s ({best:.3f})  CPU {cpu:6.3f} s{verdict}{note}")
    if not args.no_worker:
        mem = worker_memory()
        print(f"\none Dask worker, RSS: bare {mem['bare']:.0f} MiB; before its first trial (arlo_dag.tuners.trials "
              f"imported; heavy modules: {mem['heavy'] or 'none'}) {mem['imported']:.0f} MiB  target <= "
              f"{WORKER_RSS_TARGET_MIB} MiB: {'yes' if mem['imported'] <= WORKER_RSS_TARGET_MIB else 'NO'}; after "
              f"receiving a CarOnHill trial's environment (MushroomRL) {mem['with_env']:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
