"""Tuner benchmarks: trials/min with 1 vs 2 Dask workers, data-generation runs in a 20-trial tuning,
the framework's own time per trial (a stage that sleeps 1 s).

    python benchmarks/bench_tuners.py [--trials 8]
"""

import argparse
import json
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from scaling_sim_blocks import SleepBlock  # noqa: E402

from arlo_dag import (  # noqa: E402
    DaskExecutor,
    LoadSameEnv,
    SomeSpecificMetric,
    TunerOptuna,
)
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline  # noqa: E402


def _tuner(tmp, name, n_trials, metric=None, block=None, loader=None, sizes=None):
    metric = metric or car_on_hill_metric(5)
    sizes = sizes or {"n_samples": 1500, "n_iterations": (8, 6, 10), "n_estimators": (10, 8, 12)}
    block = block or tunable_offline_pipeline(metric, **sizes)
    return TunerOptuna(block_to_opt=block, eval_metric=metric, input_loader=loader or LoadSameEnv("e"),
                       obj_name=name, n_trials=n_trials, n_holdout_seeds=0, run_dir=os.path.join(tmp, name),
                       verbosity=0, progress=False, create_heatmap=False)


# trials of about 2-3 s each, so that scheduling is small beside the work
SPEED_SIZES = {"n_samples": 3000, "n_iterations": (15, 12, 18), "n_estimators": (30, 25, 35)}


def trials_per_minute(tmp, n_trials):
    """The same study (same sampler seed) on 1 then 2 workers, each with its own store whose data
    generation stage is warmed first, so both time the FQI trials only."""
    out = {}
    for workers in (1, 2):
        with DaskExecutor(n_workers=workers) as ex:
            ex.client.wait_for_workers(workers)
            tuner = _tuner(tmp, f"speed{workers}", n_trials, sizes=SPEED_SIZES)
            store = os.path.join(tmp, f"store{workers}")
            tuner.block_to_opt.list_of_block_objects[0].learn(env=car_on_hill_env(), store=store)
            t0 = time.perf_counter()
            tuner.tune(env=car_on_hill_env(), executor=ex, store=store)
            out[workers] = 60 * n_trials / (time.perf_counter() - t0)
    return out


def data_generation_runs(tmp, n_trials=20):
    tuner = _tuner(tmp, "gen_runs", n_trials)
    tuner.tune(env=car_on_hill_env(), store=os.path.join(tmp, "store_gen"))
    df = tuner.trials_dataframe()
    return sum(list(x).count("0:random_data") for x in df.stages_run)


class _Constant(SomeSpecificMetric):
    requires_env = True

    def evaluate(self, block_res, block=None, train_data=None, env=None):
        self.eval_mean, self.eval_var = 1.0, 0.0
        return 1.0


def framework_time(tmp, n_trials=5):
    metric = _Constant(obj_name="const")
    block = SleepBlock(eval_metric=metric, obj_name="sleep")  # its stage sleeps 1 s and passes its inputs through
    params = block.get_params()
    params["seconds"] = params["seconds"].with_value(1.0)
    block.set_params(params)
    tuner = _tuner(tmp, "overhead", n_trials, metric=metric, block=block)
    t0 = time.perf_counter()
    tuner.tune(env=car_on_hill_env(), store=os.path.join(tmp, "store_sleep"))
    total = time.perf_counter() - t0
    df = tuner.trials_dataframe()
    per_trial = df.duration_s.mean()
    return {"per_trial_s": per_trial, "stage_s": df.stage_seconds.mean(), "overhead_s": per_trial - 1.0,
            "tune_total_s": total}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=8)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        print("framework time per 1-s trial:", json.dumps(framework_time(tmp)))
        print("data generation runs in a 20-trial tuning:", data_generation_runs(tmp))
        tpm = trials_per_minute(tmp, args.trials)
        print(f"trials/min: 1 worker {tpm[1]:.1f}, 2 workers {tpm[2]:.1f}, speed-up {tpm[2] / tpm[1]:.2f}x")
