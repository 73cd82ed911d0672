"""`python -m arlo_dag run FILE --scheduler ADDRESS` sends a tuner's trials to an existing cluster."""

import os
import subprocess
import sys

import pandas as pd

from tests.test_dask_cluster import ROOT, cluster  # noqa: F401  (the fixture)

TUNER_FILE = '''
from arlo_dag import LoadSameEnv, TunerOptuna
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

metric = car_on_hill_metric(3)
env = car_on_hill_env()
tuner = TunerOptuna(block_to_opt=tunable_offline_pipeline(metric, n_samples=400, n_iterations=(4, 3, 6),
                                                          n_estimators=(5, 4, 8)),
                    eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="cli_cluster", n_trials=4,
                    n_holdout_seeds=0, verbosity=0, progress=False, create_heatmap=False)
'''


def test_cli_runs_trials_on_the_existing_cluster(tmp_path, cluster):  # noqa: F811
    address, procs = cluster
    (tmp_path / "tune.py").write_text(TUNER_FILE)
    env = {**os.environ, "PYTHONPATH": ROOT, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-m", "arlo_dag", "run", "tune.py", "--scheduler", address,
                          "--cache-dir", str(tmp_path / "cache"), "--run-dir", str(tmp_path / "run"), "--no-progress"],
                         capture_output=True, text=True, cwd=tmp_path, env=env, timeout=400)
    assert out.returncode == 0, out.stderr[-3000:]
    df = pd.read_csv(tmp_path / "run" / "cli_cluster" / "trials.csv")
    assert len(df) == 4 and (df.status == "complete").all()
    worker_pids = {int(w.rsplit(":", 1)[1]) for w in df.worker}
    assert worker_pids <= {procs["w1"].pid, procs["w2"].pid}  # the trials ran on the cluster's workers
