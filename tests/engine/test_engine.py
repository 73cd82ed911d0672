"""The engine: cache hits on reruns, swaps reuse upstream stages, failures keep finished stages."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from arlo_dag import DaskExecutor, StageError
from tests.conftest import make_small_offline_pipeline, small_fqi_params


def statuses(pipeline):
    return [r.status for r in pipeline.last_run.records]


@pytest.mark.slow
def test_rerun_is_all_hits_and_same_result(store, car_on_hill):
    pipe = make_small_offline_pipeline()
    first = pipe.learn(env=car_on_hill, store=store, progress=False)
    assert statuses(pipe) == ["miss"] * 5
    again = make_small_offline_pipeline()
    second = again.learn(env=car_on_hill, store=store, progress=False)
    assert statuses(again) == ["hit"] * 5
    assert second.policy_eval == first.policy_eval
    assert second.train_data == first.train_data


@pytest.mark.slow
def test_swap_of_last_block_reuses_upstream(store, car_on_hill):
    make_small_offline_pipeline().learn(env=car_on_hill, store=store, progress=False)
    swapped = make_small_offline_pipeline()
    fqi = swapped.list_of_block_objects[-1]
    params = fqi.get_params()
    params["n_estimators"] = params["n_estimators"].with_value(7)
    fqi.set_params(params)
    swapped.learn(env=car_on_hill, store=store, progress=False)
    assert statuses(swapped) == ["hit", "hit", "hit", "miss", "miss"]


@pytest.mark.slow
def test_seed_change_recomputes_everything(store, car_on_hill):
    make_small_offline_pipeline().learn(env=car_on_hill, store=store, progress=False)
    other = make_small_offline_pipeline()
    other.list_of_block_objects[0].set_local_prng(99)
    other.learn(env=car_on_hill, store=store, progress=False)
    assert statuses(other)[0] == "miss"


@pytest.mark.slow
def test_passthrough_dataset_is_stored_once(store, car_on_hill):
    make_small_offline_pipeline().learn(env=car_on_hill, store=store, progress=False)
    with_parquet = [e for e in store.entries() if "train_data.parquet" in e.files]
    assert len(with_parquet) == 1


@pytest.mark.slow
def test_failed_stage_keeps_finished_stages(store, car_on_hill):
    pipe = make_small_offline_pipeline()

    def boom(params, data, env, seed):
        raise StageError("learning produced NaN")

    fqi = pipe.list_of_block_objects[-1]
    fqi.stage_function = boom
    with pytest.raises(StageError):
        pipe.learn(env=car_on_hill, store=store, progress=False)
    assert len(store.entries()) == 3  # gen, prep, fe
    good = make_small_offline_pipeline()
    good.learn(env=car_on_hill, store=store, progress=False)
    assert statuses(good) == ["hit", "hit", "hit", "miss", "miss"]


@pytest.mark.slow
def test_sigkill_mid_run_leaves_only_readable_entries(tmp_path):
    cache = tmp_path / "cache"
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {os.getcwd()!r})
        from tests.conftest import make_small_offline_pipeline
        from stages import BaseCarOnHill
        pipe = make_small_offline_pipeline(n_samples=300)
        fqi = pipe.list_of_block_objects[-1]
        original = fqi.stage_function
        def slow(params, data, env, seed):
            from arlo_dag import Store
            t = time.time()  # upstream entries are written in the background while this stage runs
            while len(Store({str(cache)!r}).entries()) < 3 and time.time() - t < 30:
                time.sleep(0.05)
            print('FQI-STARTED', flush=True)
            time.sleep(60)
            return original(params, data, env, seed)
        fqi.stage_function = slow
        pipe.learn(env=BaseCarOnHill(obj_name='c', verbosity=0), store={str(cache)!r}, progress=False)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    line = ""
    while time.time() < deadline and "FQI-STARTED" not in line:
        line = proc.stdout.readline()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    from arlo_dag import Store
    from stages import BaseCarOnHill

    store = Store(str(cache))
    assert len(store.entries()) == 3
    resumed = make_small_offline_pipeline(n_samples=300)
    resumed.learn(env=BaseCarOnHill(obj_name="c", verbosity=0), store=store, progress=False)
    assert statuses(resumed) == ["hit", "hit", "hit", "miss", "miss"]


@pytest.mark.slow
@pytest.mark.dask
def test_dask_executor_runs_the_same_plan(store, car_on_hill):
    serial = make_small_offline_pipeline()
    expected = serial.learn(env=car_on_hill, store=False, progress=False)
    with DaskExecutor(n_workers=1) as ex:
        pipe = make_small_offline_pipeline()
        out = pipe.learn(env=car_on_hill, store=store, executor=ex, progress=False)
        assert statuses(pipe) == ["miss"] * 5
        pipe2 = make_small_offline_pipeline()
        pipe2.learn(env=car_on_hill, store=store, executor=ex, progress=False)
        assert statuses(pipe2) == ["hit"] * 5
    assert np.isclose(out.policy_eval["eval_mean"], expected.policy_eval["eval_mean"])


def test_standalone_block_learn_on_given_data(store, car_on_hill):
    from arlo_dag import DiscountedReward
    from stages import ModelGenerationMushroomOfflineFQI

    data = make_small_offline_pipeline().list_of_block_objects[0].learn(env=car_on_hill, store=store).train_data
    fqi = ModelGenerationMushroomOfflineFQI(eval_metric=DiscountedReward(obj_name="dr", n_episodes=2, batch=True),
                                           obj_name="fqi", algo_params=small_fqi_params())
    out = fqi.learn(train_data=data, env=car_on_hill, store=store)
    assert out.policy is not None and out.policy_eval is not None
    assert [r.status for r in fqi.last_run.records] == ["miss", "miss"]
