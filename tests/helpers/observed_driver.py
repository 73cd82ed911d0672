"""Runs the observed-inputs catalogue's pipelines in a fresh process (used by tests/test_observed_inputs.py).

    python observed_driver.py STORE CASES_DIR CASE [CASE ...] [--uncached] [--dask] [--seed-random N]

Each case is a module ``CASES_DIR/<case>/case_block.py`` defining ``CaseBlock``; the pipeline is a small
random-data generation followed by that block.  Prints one JSON object: ``{case: {"statuses": [...],
"result": repr(sum of rewards), "reasons": [...]}}``.
"""

import argparse
import importlib
import json
import random
import sys


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("store")
    parser.add_argument("cases_dir")
    parser.add_argument("cases", nargs="+")
    parser.add_argument("--uncached", action="store_true")
    parser.add_argument("--dask", action="store_true")
    parser.add_argument("--seed-random", type=int, default=None)
    args = parser.parse_args()
    if args.seed_random is not None:  # a pipeline file seeding the global generators before the run
        import numpy as np

        random.seed(args.seed_random)
        np.random.seed(args.seed_random)

    from arlo_dag import DiscountedReward, Integer, OfflineRLPipeline
    from arlo_dag.engine.cache import Store
    from stages import BaseCarOnHill, DataGenerationRandomUniformPolicy

    executor = None
    if args.dask:
        import os

        from arlo_dag.engine.executor import DaskExecutor

        # the workers import the cases' modules as a cluster's workers import a user's, from their path (a
        # local cluster's worker processes start with this process's sys.path)
        folders = [f"{args.cases_dir}/{case}" for case in args.cases]
        os.environ["PYTHONPATH"] = os.pathsep.join([*folders, os.environ.get("PYTHONPATH", "")])
        sys.path[:0] = folders

        executor = DaskExecutor(n_workers=1)
    store = False if args.uncached else Store(args.store)
    env = BaseCarOnHill(obj_name="car", verbosity=0)
    out = {}
    try:
        for case in args.cases:
            sys.path.insert(0, f"{args.cases_dir}/{case}")  # kept: some cases import their helpers at run time
            module = importlib.import_module(f"case_block_{case}")
            metric = DiscountedReward(obj_name="dr", n_episodes=1, batch=True, verbosity=0)
            gen = DataGenerationRandomUniformPolicy(
                eval_metric=metric, obj_name="gen", seeder=2, verbosity=0,
                algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=120, obj_name="ns")})
            block = module.CaseBlock(eval_metric=metric, obj_name=f"case_{case}", verbosity=0)
            pipeline = OfflineRLPipeline(list_of_block_objects=[gen, block], eval_metric=metric,
                                         obj_name=f"observed_{case}", verbosity=0)
            result = pipeline.learn(env=env, store=store, executor=executor, progress=False)
            records = pipeline.last_run.records
            out[case] = {"statuses": [r.status for r in records], "reasons": [r.reason for r in records],
                         "result": repr(float(result.train_data.get_rewards().sum())),
                         "observed": [r.observed or [] for r in records]}
    finally:
        if executor is not None:
            executor.close()
    print("RESULT " + json.dumps(out))


if __name__ == "__main__":
    main()
    # the result is printed: leave without the interpreter's shutdown, where a library's native thread still
    # running has aborted the process ("terminate called without an active exception") after its work was done
    sys.stdout.flush()
    sys.stderr.flush()
    import os

    os._exit(0)
