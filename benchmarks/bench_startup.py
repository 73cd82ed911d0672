"""Start-up of ``python -m arlo_dag`` as whole processes (issue 12), against the targets.

    OMP_NUM_THREADS=1 python benchmarks/bench_startup.py [--repeats 5] [--cache-dir DIR]

Times, as the median of ``--repeats`` runs of a fresh interpreter each: ``--help``, ``--version``,
``cache ls`` (of the cache below) and a fully cached default ``run`` (the built-in CarOnHill
pipeline; the cache is filled by one untimed run first, which takes about a minute cold).  Each
timed run must report every stage from the cache, else the script says so.  For context it also
times ``python -c pass`` and ``python -c 'import torch'`` (the default pipeline file imports
MushroomRL, which imports torch: a cached run cannot avoid that one).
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
TARGETS = {"--help": 1.0, "cache ls": 1.0, "--version": None, "cached default run": 2.5}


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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cache-dir", default=None, help="default: a fresh temporary directory (filled cold)")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
