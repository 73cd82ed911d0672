"""Cache-key cost: building the keys of a real pipeline, cold and memoised, and the warm
rerun of the 5k-sample CarOnHill pipeline against its cold run.

    OMP_NUM_THREADS=1 python benchmarks/bench_keys.py [--repeats 20]

The pipeline is workload W1 of ``bench_workloads.py``: 5,000 random CarOnHill samples -> identity ->
identity -> FQI (scikit-learn extra-trees, 20 trees, 10 iterations, greedy policy) ->
DiscountedReward (10 episodes, batch), learnt in process (no interpreter start-up).

Figures printed:
- keys, first plan in the process: every stage function, block class and library identity walked
  (bytecode analysed, distributions looked up);
- keys, walk only: the same after forgetting the digests remembered across walks (the bytecode
  analysis stays memoised), i.e. what a plan costs when every piece of code changed;
- keys, memoised: a fresh pipeline object each time, nothing changed (the cost of an unchanged
  rerun's keys: identity checks of every global, member and default the remembered digests came
  from);
- cold learn, warm learn (every stage a hit) and their ratio (target <= 0.05).
"""

import argparse
import os
import sys
import tempfile
from functools import partial

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from arlo_dag import Store  # noqa: E402
from arlo_dag.identity.code_memo import REMEMBERED  # noqa: E402  (the memo itself: forgotten for "walk only")
from benchmarks.bench_engine import timed  # noqa: E402
from benchmarks.bench_workloads import SIZES, w1_pipeline  # noqa: E402
from stages import BaseCarOnHill  # noqa: E402


def w1():
    return w1_pipeline(SIZES["full"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    env = BaseCarOnHill(obj_name="car_on_hill", verbosity=0)

    plan, first = timed(lambda: w1().plan(env=env))
    n_nodes = len(plan.nodes)
    walks = []
    for _ in range(5):
        REMEMBERED.clear()
        walks.append(timed(lambda: w1().plan(env=env))[1])
    w1().plan(env=env)
    memo = [timed(lambda: w1().plan(env=env))[1] for _ in range(args.repeats)]
    print(f"keys of the {n_nodes}-stage W1 pipeline (incl. the environment snapshot's fingerprint):")
    print(f"    first plan in the process:       {first * 1000:7.1f} ms")
    print(f"    walk only (remembered forgotten): {np.median(walks) * 1000:7.1f} ms  (median of {len(walks)})")
    print(f"    memoised, nothing changed:        {np.median(memo) * 1000:7.1f} ms  (median of {len(memo)}) = "
          f"{np.median(memo) * 1000 / n_nodes:.2f} ms per stage")

    with tempfile.TemporaryDirectory() as tmp:
        store = Store(os.path.join(tmp, "cache"))
        cold_pipe = w1()
        _, cold = timed(lambda: cold_pipe.learn(env=env, store=store, progress=False))
        warms = []
        for _ in range(5):
            warm_pipe = w1()
            _, warm = timed(partial(warm_pipe.learn, env=env, store=store, progress=False))
            assert all(r.status == "hit" for r in warm_pipe.last_run.records), warm_pipe.last_run.records
            warms.append(warm)
        warm = float(np.median(warms))
        print(f"W1 cold learn: {cold:.3f} s")
        for r in cold_pipe.last_run.records:
            print(f"    {r.label:50s} {r.status:5s} {r.seconds:8.3f} s")
        print(f"W1 warm learn (all hits), median of 5: {warm * 1000:.1f} ms = {warm / cold:.4f} x cold (target <= 0.05)")
        for r in warm_pipe.last_run.records:
            print(f"    {r.label:50s} {r.status:5s} {r.seconds * 1000:8.1f} ms")


if __name__ == "__main__":
    main()
