"""A tuner's n_jobs (trials on that many worker processes, or in this process) and ARLO's
create_explanatory_heatmap keyword as an alias of create_heatmap."""

import os
import socket

import numpy as np
import pytest

from arlo_dag import (
    ArloTypeError,
    ArloValueError,
    LoadSameEnv,
    LoadUniformSubSampleWithReplacementAndEnv,
    SerialExecutor,
    TunerGenetic,
    TunerOptuna,
)
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_fqi
from tests.helpers.score_toys import ScoreBlock as _ScoreBlock
from tests.helpers.score_toys import ScoreMetric as _ScoreMetric
from tests.helpers.score_toys import score_tuner as _score_tuner


# -- n_jobs -----------------------------------------------------------------------------------------------
def _fqi_optuna(tmp_path, name, **kw):
    metric = car_on_hill_metric(2)
    return TunerOptuna(block_to_opt=tunable_fqi(metric, name="fqi", n_iterations=(2, 1, 3)), eval_metric=metric,
                       input_loader=LoadUniformSubSampleWithReplacementAndEnv("sub", single_split_length=150),
                       obj_name=name, sampler="RANDOM", n_holdout_seeds=0, run_dir=str(tmp_path / name),
                       verbosity=0, progress=False, create_heatmap=False, **kw)


@pytest.mark.slow
@pytest.mark.dask
def test_n_jobs_runs_trials_on_that_many_worker_processes(tmp_path, car_data):
    tuner = _fqi_optuna(tmp_path, "par", n_trials=4, n_jobs=2)
    best, best_eval = tuner.tune(train_data=car_data, env=car_on_hill_env(), store=str(tmp_path / "store"))
    assert best is not None and np.isfinite(best_eval)
    df = tuner.trials_dataframe()
    assert len(df) == 4 and set(df.status) == {"complete"}
    me = f"{socket.gethostname()}:{os.getpid()}"
    workers = set(df.worker)
    assert me not in workers  # not run in this process
    assert len(workers) == 2  # two different worker processes
    assert isinstance(tuner.executor, SerialExecutor)  # the LocalCluster was closed and dropped


def test_n_jobs_1_runs_in_this_process(tmp_path):
    tuner = _score_tuner(TunerOptuna, tmp_path, n_trials=2, sampler="RANDOM")
    tuner.tune(env=car_on_hill_env(), store=False)
    assert set(tuner.trials_dataframe().worker) == {f"{socket.gethostname()}:{os.getpid()}"}


# -- create_explanatory_heatmap ---------------------------------------------------------------------------
@pytest.mark.parametrize("cls", [TunerOptuna, TunerGenetic])
def test_arlo_heatmap_keyword_is_an_alias(tmp_path, cls):
    metric = _ScoreMetric(obj_name="score")
    block = _ScoreBlock(eval_metric=metric, obj_name="b")

    def make(**kw):
        return cls(block_to_opt=block, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="h",
                   run_dir=str(tmp_path / "h"), **kw)

    assert make().create_heatmap is True  # the reference's tune() always draws it
    off = make(create_explanatory_heatmap=False)
    assert off.create_heatmap is False and off.create_explanatory_heatmap is False
    assert make(create_explanatory_heatmap=True).create_heatmap is True
    assert make(create_heatmap=False, create_explanatory_heatmap=False).create_heatmap is False
    with pytest.raises(ArloValueError, match="create_explanatory_heatmap"):
        make(create_heatmap=True, create_explanatory_heatmap=False)
    with pytest.raises(ArloTypeError, match="create_explanatory_heatmap"):
        make(create_explanatory_heatmap="yes")
    assert callable(off.create_explanatory_heatmap_hyperparameters)
    with pytest.raises(ArloValueError, match="tune"):
        off.create_explanatory_heatmap_hyperparameters()  # before tune(): nothing to draw from


def test_heatmap_alias_false_draws_no_heatmap(tmp_path):
    tuner = _score_tuner(TunerOptuna, tmp_path, n_trials=4, sampler="RANDOM", create_heatmap=None,
                         create_explanatory_heatmap=False)
    tuner.tune(env=car_on_hill_env(), store=False)
    assert not os.path.exists(os.path.join(tuner.run_dir, "heatmap_hyperparameters.html"))
