"""Engine benchmarks: cold run, warm rerun, swap of the last block, per-stage overhead.

    python benchmarks/bench_engine.py [--quick]

Prints each figure with its target.  --quick uses a 10,000-sample default pipeline.
"""

import argparse
import os
import sys
import tempfile
import time
from functools import partial

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from arlo_dag import BlockOutput, Capabilities, DataPreparation, Store, stage  # noqa: E402
from arlo_dag.engine.metric import evaluation_stage  # noqa: E402
from pipelines.default import build_pipeline  # noqa: E402
from stages import BaseCarOnHill, ModelGenerationMushroomOfflineFQI  # noqa: E402


@stage(version="1")
def one_second_stage(params, data, env, seed):
    """Sleeps one second and returns a new dataset of the same size (so the store writes it)."""
    time.sleep(1.0)
    return BlockOutput(obj_name="sleep", train_data=data.copy_with(rewards=data.get_rewards() + 1.0), env=env)


class DataPreparationSleep(DataPreparation):
    capabilities = Capabilities(online=False, offline=True)
    is_parametrised = False
    stage_function = staticmethod(one_second_stage)


def run_stage_alone(block, metric, data, env_spec):
    """The block's stage and its evaluation called directly: no plan, no checks, no store."""
    out = block.stage_function(block.stage_params(), data, env_spec, block.seeder)
    evaluation_stage({"metric": metric, "upstream": out, "block": block}, data, env_spec, metric.seeder)


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n = 10000 if args.quick else 50000
    env = BaseCarOnHill(obj_name="car_on_hill", verbosity=0)
    with tempfile.TemporaryDirectory() as tmp:
        store = Store(os.path.join(tmp, "cache"))
        cold_pipe = build_pipeline(n_samples=n)
        out, cold = timed(lambda: cold_pipe.learn(env=env, store=store, progress=False))
        print(f"cold run of the default pipeline ({n} samples): {cold:.2f} s")
        for r in cold_pipe.last_run.records:
            print(f"    {r.label:50s} {r.status:5s} {r.seconds:8.3f} s")
        warm_pipe = build_pipeline(n_samples=n)
        _, warm = timed(lambda: warm_pipe.learn(env=env, store=store, progress=False))
        assert all(r.status == "hit" for r in warm_pipe.last_run.records)
        print(f"warm rerun, unchanged: {warm:.3f} s = {warm / cold:.4f} x cold (target <= 0.02)")

        metric = cold_pipe.eval_metric
        data, env_spec = out.train_data, out.env
        swaps, alones = [], []
        for repeat in range(3):  # each repeat forces the swapped stage to run again (--recompute)
            swapped_block = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi_xgboost")
            swap_pipe = build_pipeline(n_samples=n, model_block=swapped_block, name="swapped")
            _, swap = timed(partial(swap_pipe.learn, env=env, store=store, progress=False,
                                    recompute=[] if repeat == 0 else ["fqi_xgboost"]))
            statuses = [r.status for r in swap_pipe.last_run.records]
            assert statuses[:3] == ["hit", "hit", "hit"] and set(statuses[3:]) <= {"miss", "forced"}, statuses
            _, alone_t = timed(partial(run_stage_alone, swapped_block, metric, data, env_spec))
            swaps.append(swap)
            alones.append(alone_t)
        print("swap of the last block: " + ", ".join(f"{r.name} {r.status}" for r in swap_pipe.last_run.records))
        swap, alone_t = float(np.median(swaps)), float(np.median(alones))
        print(f"swapped pipeline {swap:.2f} s vs the swapped stage + its evaluation alone {alone_t:.2f} s "
              f"(medians of 3) = {swap / alone_t:.3f} x (target <= 1.1); runs: "
              + ", ".join(f"{a:.2f}/{b:.2f}" for a, b in zip(swaps, alones)))

        print(per_stage_overhead(env, n, store))


def per_stage_overhead(env, n, store, repeats=5):
    """Per-stage overhead: a 1-second stage on the default dataset, run through the engine.

    Each repeat forces the stage to run (``recompute``: it runs and writes its dataset), then runs
    again (a hit).  The median of the repeats is reported.
    """
    from arlo_dag import OfflineRLPipeline, SomeSpecificMetric

    ph = SomeSpecificMetric(obj_name="none")
    gen = build_pipeline(n_samples=n).list_of_block_objects[0]
    gen.set_metric(ph)
    misses, hits = [], []
    for _ in range(repeats):
        for attempt, sink in (("forced", misses), ("hit", hits)):
            sleeper = DataPreparationSleep(eval_metric=ph, obj_name="sleep")
            pipe = OfflineRLPipeline([gen, sleeper], eval_metric=ph, obj_name="overhead")
            pipe.learn(env=env, store=store, progress=False, recompute=["sleep"] if attempt == "forced" else [])
            rec = pipe.last_run.records[1]
            assert rec.status == attempt, (rec.status, attempt)
            sink.append(rec.seconds)
    miss, hit = float(np.median(misses)), float(np.median(hits))
    return (f"1-second stage through the engine (miss: look-up + run + write {n} samples), median of {repeats}: "
            f"{miss:.3f} s -> overhead {(miss - 1.0) * 100:.1f} % (target < 5 %; runs: "
            + ", ".join(f"{m:.3f}" for m in misses) + ")\n"
            f"same stage served from the store (hit), median: {hit * 1000:.1f} ms")


if __name__ == "__main__":
    main()
