"""`python -m arlo_dag run FILE --scheduler ADDRESS` (or `--cluster MODULE:FACTORY`) sends a tuner's trials to an
existing cluster; an unusable one is refused before the pipeline file is imported."""

import os
import subprocess
import sys

import pandas as pd
import pytest

from tests.helpers.dask_processes import ROOT, running_cluster
from tests.helpers.tuner_files import tuner_file

TUNER_FILE = tuner_file("cli_cluster", n_episodes=3, n_samples=400, n_iterations=(4, 3, 6), n_estimators=(5, 4, 8),
                        n_trials=4, quiet=True)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """One scheduler and two workers for both runs below: neither stops or changes them (the second checks that
    the scheduler outlives its run), and each run has its own store and run folder."""
    with running_cluster(tmp_path_factory.mktemp("cluster")) as running:
        yield running


@pytest.mark.slow
@pytest.mark.dask
def test_cli_runs_trials_on_the_existing_cluster(tmp_path, cluster):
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


CLUSTERS_FILE = '''
import os

from distributed import Client


def external():
    """A client of the scheduler the test started (a SLURMCluster or a KubeCluster would be returned alike)."""
    return Client(os.environ["ARLO_TEST_SCHEDULER"], timeout=30)


def broken():
    raise RuntimeError("no cluster today")
'''

# a pipeline file whose import leaves a mark: nothing of it may run when the cluster is refused
MARKING_FILE = '''
open("imported.txt", "w").write("the file was imported")
from tests.conftest import make_small_offline_pipeline
from stages import BaseCarOnHill
pipeline = make_small_offline_pipeline(n_samples=100)
env = BaseCarOnHill(obj_name="c", verbosity=0)
'''


def _cli(tmp_path, *argv, extra_env=None):
    env = {**os.environ, "PYTHONPATH": ROOT, "OMP_NUM_THREADS": "1", **(extra_env or {})}
    return subprocess.run([sys.executable, "-m", "arlo_dag", "run", *argv, "--cache-dir", str(tmp_path / "cache"),
                           "--run-dir", str(tmp_path / "run"), "--no-progress"],
                          capture_output=True, text=True, cwd=tmp_path, env=env, timeout=400)


@pytest.mark.slow
@pytest.mark.dask
def test_cli_runs_trials_on_a_cluster_object_from_a_factory(tmp_path, cluster):
    address, procs = cluster
    (tmp_path / "tune.py").write_text(TUNER_FILE)
    (tmp_path / "clusters.py").write_text(CLUSTERS_FILE)
    out = _cli(tmp_path, "tune.py", "--cluster", "clusters:external", extra_env={"ARLO_TEST_SCHEDULER": address})
    assert out.returncode == 0, out.stderr[-3000:]
    df = pd.read_csv(tmp_path / "run" / "cli_cluster" / "trials.csv")
    assert len(df) == 4 and (df.status == "complete").all()
    assert {int(w.rsplit(":", 1)[1]) for w in df.worker} <= {procs["w1"].pid, procs["w2"].pid}
    assert procs["scheduler"].poll() is None  # the run closed its client, not the cluster it did not start


@pytest.mark.slow
@pytest.mark.parametrize("argv, message", [
    (("--scheduler", "tcp://127.0.0.1:1"), "tcp://127.0.0.1:1"),
    (("--cluster", "clusters.py:broken"), "no cluster today"),
    (("--cluster", "clusters"), "MODULE:FACTORY"),
    (("--cluster", "clusters:nothing"), "no callable 'nothing'"),
])
def test_an_unusable_cluster_is_refused_before_the_pipeline_file_is_imported(tmp_path, argv, message):
    (tmp_path / "p.py").write_text(MARKING_FILE)
    (tmp_path / "clusters.py").write_text(CLUSTERS_FILE)
    out = _cli(tmp_path, "p.py", *argv)
    assert out.returncode == 2 and message in out.stderr, out.stderr[-2000:]
    assert not (tmp_path / "imported.txt").exists()
