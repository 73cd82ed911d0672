"""Trials on a real Dask cluster: `dask scheduler` and two `dask worker` processes on 127.0.0.1.

One worker is killed (SIGKILL) while it runs a trial: the trial is retried on the other worker and
the tuning finishes with every trial recorded.
"""

import signal
import threading
import time

import pandas as pd
import pytest

from arlo_dag import DaskExecutor, LoadSameEnv, SchedulerUnreachableError, TunerOptuna
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline
from tests.helpers.dask_processes import running_cluster


@pytest.mark.slow
@pytest.mark.dask
def test_local_cluster_memory_limit_per_worker():
    """A local cluster's per-worker memory limit is ours to set (Dask's default, the machine's memory over the
    workers, is below a MushroomRL worker's size on a small machine with many workers)."""
    from arlo_dag import ArloValueError

    with DaskExecutor(n_workers=1, memory_limit="1GiB") as ex:
        limits = [w["memory_limit"] for w in ex.client.scheduler_info()["workers"].values()]
    assert limits == [2**30]
    with pytest.raises(ArloValueError, match="memory_limit"):
        DaskExecutor(address="tcp://127.0.0.1:1", memory_limit="1GiB")


@pytest.mark.slow
def test_unreachable_scheduler_fails_fast_with_the_address():
    start = time.perf_counter()
    with pytest.raises(SchedulerUnreachableError, match="tcp://127.0.0.1:9"):
        DaskExecutor(address="tcp://127.0.0.1:9", timeout=2)
    assert time.perf_counter() - start < 30


@pytest.fixture
def cluster(tmp_path):
    """A fresh cluster for each test (the test below kills one of its workers)."""
    with running_cluster(tmp_path) as running:
        yield running


@pytest.mark.slow
@pytest.mark.dask
def test_worker_killed_mid_trial(tmp_path, cluster):
    address, procs = cluster
    executor = DaskExecutor(address=address, timeout=30, retries=2)
    executor.client.wait_for_workers(2, timeout=90)
    assert executor.n_workers == 2
    killed = {}

    def kill_a_worker_running_a_trial():
        deadline = time.time() + 120
        while time.time() < deadline and not killed:
            for addr, keys in executor.client.processing().items():
                if any(str(k).startswith("trial-") and "inputs" not in str(k) for k in keys):
                    name = executor.client.scheduler_info()["workers"][addr]["name"]
                    time.sleep(0.3)  # well inside the trial
                    procs[name].send_signal(signal.SIGKILL)
                    killed[name] = addr
                    return
            time.sleep(0.05)

    metric = car_on_hill_metric(3)
    pipe = tunable_offline_pipeline(metric, n_samples=600, n_iterations=(8, 6, 10), n_estimators=(10, 8, 12))
    tuner = TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="dask",
                        n_trials=4, n_holdout_seeds=0, run_dir=str(tmp_path / "run"), verbosity=0, progress=False,
                        create_heatmap=False)
    killer = threading.Thread(target=kill_a_worker_running_a_trial)
    killer.start()
    try:
        best, best_eval = tuner.tune(env=car_on_hill_env(), executor=executor, store=str(tmp_path / "store"))
    finally:
        killer.join()
        executor.close()
    assert killed, "no worker was killed"
    df = pd.read_csv(tmp_path / "run" / "trials.csv")
    assert len(df) == 4 and (df.status == "complete").all()
    survivors = {w for w in df.worker}
    assert len(survivors) >= 1 and best is not None
    assert tuner.study is not None and len([t for t in tuner.study.trials if t.state.name == "COMPLETE"]) == 4
