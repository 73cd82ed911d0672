"""Bad input: each raises an ArloError subclass naming the block and the argument,
before any expensive work (tiny data; stages that must not run are made to fail loudly)."""

import socket
import threading
import time

import numpy as np
import pytest
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import Parameter
from sklearn.ensemble import ExtraTreesRegressor

import stages
from arlo_dag import (
    BlockOutput,
    Box,
    CapabilityError,
    Categorical,
    DataPreparation,
    DataSetError,
    DiscountedReward,
    Discrete,
    Integer,
    OfflineRLPipeline,
    Real,
    TabularDataSet,
    stage,
)
from arlo_dag.core.errors import ArloTypeError, ArloValueError, SchedulerUnreachableError
from arlo_dag.engine.executor import DaskExecutor, make_executor


def metric():
    return DiscountedReward(obj_name="dr", n_episodes=2, batch=True, verbosity=0)


def hp(cls, name, value):
    return cls(hp_name=name, current_actual_value=value, obj_name=f"{name}_x")


def trees(**over):
    params = {"policy": hp(Categorical, "policy", EpsGreedy(epsilon=Parameter(value=0))),
              "approximator": hp(Categorical, "approximator", ExtraTreesRegressor),
              "n_iterations": hp(Integer, "n_iterations", 2), "n_estimators": hp(Integer, "n_estimators", 5)}
    params.update(over)
    return params


def fqi(**over):
    return stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=trees(**over), verbosity=0)


def car():
    return stages.BaseCarOnHill(obj_name="car", verbosity=0)


def generated(env, n=60):
    gen = stages.DataGenerationRandomUniformPolicy(metric(), "gen", verbosity=0,
                                                   algo_params={"n_samples": hp(Integer, "n_samples", n)})
    return gen.learn(env=env, store=False).train_data


@pytest.fixture
def no_learning(monkeypatch):
    """Make MushroomRL's FQI fit and data generation fail loudly: the error must come first."""
    from mushroom_rl.algorithms.value import FQI

    def boom(*a, **k):
        raise AssertionError("expensive work started before the bad input was refused")

    monkeypatch.setattr(FQI, "fit", boom)
    monkeypatch.setattr(stages.data.generation, "generate_samples", boom)


# -- model generation hyper-parameters ----------------------------------------------------------------------

def test_empty_dataset(no_learning):
    empty = TabularDataSet(dataset=None, observation_space=Box(low=-np.ones(2), high=np.ones(2)),
                           action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                           gamma=0.9, horizon=10, obj_name="empty")
    with pytest.raises(DataSetError, match="'fqi'.*'train_data'.*'empty'.*no samples"):
        fqi().learn(train_data=empty, store=False)
    zero = TabularDataSet.from_arrays(np.zeros((0, 2)), np.zeros((0, 1), dtype=int), np.zeros(0), np.zeros((0, 2)),
                                      np.zeros(0), np.zeros(0), like=empty)
    with pytest.raises(DataSetError, match="'fqi'.*no samples"):
        fqi().learn(train_data=zero, store=False)


@pytest.mark.parametrize("over, error, message", [
    ({"n_iterations": hp(Integer, "n_iterations", 0)}, ArloValueError, r"'fqi'.*'n_iterations'.*>= 1, got 0"),
    ({"approximator": hp(Categorical, "approximator", 3)}, ArloTypeError, r"'fqi'.*'approximator'.*regressor class"),
    ({"policy": hp(Categorical, "policy", "greedy")}, ArloTypeError, r"'fqi'.*'policy'.*EpsGreedy.*'greedy'"),
])
def test_bad_fqi_hyperparameters_refused_before_learning(no_learning, over, error, message):
    data = TabularDataSet.from_arrays(np.zeros((4, 2)), np.zeros((4, 1), dtype=int), np.zeros(4), np.zeros((4, 2)),
                                      np.zeros(4), np.ones(4), observation_space=Box(low=-np.ones(2), high=np.ones(2)),
                                      action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                                      gamma=0.9, horizon=10, obj_name="d")
    with pytest.raises(error, match=message):
        fqi(**over).learn(train_data=data, store=False)


def test_algo_params_not_a_dict():
    with pytest.raises(ArloTypeError, match=r"'fqi'.*'algo_params'.*list"):
        stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=[1, 2])
    with pytest.raises(ArloTypeError, match=r"'gen'.*'algo_params'"):
        stages.DataGenerationRandomUniformPolicy(metric(), "gen", algo_params=[1, 2])


@pytest.mark.slow
def test_dataset_of_another_environment():
    grid = stages.BaseGridWorld(height=3, width=3, goal=(2, 2), obj_name="grid", verbosity=0)
    grid_data = generated(grid)
    block = fqi()
    pipe = OfflineRLPipeline([block], eval_metric=metric(), obj_name="p", verbosity=0)
    start = time.perf_counter()
    with pytest.raises(CapabilityError, match=r"'fqi'.*'train_data' and 'env'.*observation_space.*Discrete.*Box"):
        pipe.learn(train_data=grid_data, env=car(), store=False, progress=False)
    assert time.perf_counter() - start < 2 and pipe.last_run is None  # nothing ran
    with pytest.raises(CapabilityError, match="'fqi'"):
        block.learn(train_data=grid_data, env=car(), store=False)


def test_estimator_keyword_typo_refused_before_data_generation(no_learning):
    gen = stages.DataGenerationRandomUniformPolicy(metric(), "gen", verbosity=0,
                                                   algo_params={"n_samples": hp(Integer, "n_samples", 100)})
    params = trees()
    params["n_estimator"] = params.pop("n_estimators")
    typo = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=params, verbosity=0)
    pipe = OfflineRLPipeline([gen, typo], eval_metric=metric(), obj_name="p", verbosity=0)
    with pytest.raises(ArloValueError, match=r"'fqi'.*'n_estimator'.*ExtraTreesRegressor.*'n_estimators'"):
        pipe.learn(env=car(), store=False, progress=False)
    # XGBoost takes **kwargs: a near miss of a known argument is still refused
    xgb = stages.ModelGenerationMushroomOfflineFQI(metric(), "xgb", verbosity=0, algo_params={
        "n_estimator": hp(Integer, "n_estimator", 5)})
    with pytest.raises(ArloValueError, match=r"'xgb'.*'n_estimator'.*XGBRegressor.*'n_estimators'"):
        OfflineRLPipeline([gen, xgb], eval_metric=metric(), obj_name="p2", verbosity=0).learn(
            env=car(), store=False, progress=False)


# -- the command line and Dask ------------------------------------------------------------------------------

@pytest.mark.parametrize("workers", [0, -3])
def test_workers_below_one(tmp_path, capsys, workers):
    from arlo_dag.app.cli import main

    marker = tmp_path / "imported"
    (tmp_path / "p.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    code = main(["run", str(tmp_path / "p.py"), "--workers", str(workers), "--cache-dir", str(tmp_path / "c"),
                 "--run-dir", str(tmp_path / "r")])
    assert code == 2 and f"'workers' must be an int >= 1 (1: run serially), got {workers}" in capsys.readouterr().err
    assert not marker.exists()  # refused before the pipeline file was imported
    with pytest.raises(ArloValueError, match="'workers'"):
        make_executor(workers=workers)


@pytest.mark.slow
@pytest.mark.parametrize("address, message", [("foo", "HOST:PORT"), ("http://127.0.0.1:8787", "dashboard"),
                                              ("tcp://host:port", "HOST:PORT")])
def test_malformed_scheduler_address(tmp_path, capsys, address, message):
    from arlo_dag.app.cli import main

    (tmp_path / "p.py").write_text("raise SystemExit('imported')\n")
    assert main(["run", str(tmp_path / "p.py"), "--scheduler", address]) == 2
    err = capsys.readouterr().err
    assert "'scheduler'" in err and address in err and message in err
    with pytest.raises(ArloValueError, match="'scheduler'"):
        DaskExecutor(address=address)


@pytest.mark.slow
def test_an_address_that_is_not_a_dask_scheduler_fails_within_a_bounded_time():
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    accepted = []

    def accept():  # accept connections and never speak the Dask protocol
        while True:
            try:
                accepted.append(listener.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    address = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    start = time.perf_counter()
    try:
        with pytest.raises(SchedulerUnreachableError, match=address):
            DaskExecutor(address=address, timeout=3)
        assert time.perf_counter() - start < 15
        assert accepted  # it did connect: the bound is on the silent handshake, not a refused port
    finally:
        listener.close()
        for c in accepted:
            c.close()


# -- a block author's mistakes ------------------------------------------------------------------------------

@stage(version="1")
def clip_stage(params, data, env, seed):
    bound = params["bound"]
    return BlockOutput(obj_name=params["block_obj_name"], env=env,
                       train_data=data.copy_with(rewards=np.clip(data.get_rewards(), -bound, bound)))


def _box_data(n=5):
    return TabularDataSet.from_arrays(np.zeros((n, 1)), np.zeros((n, 1), dtype=int), np.arange(n, dtype=float),
                                      np.zeros((n, 1)), np.zeros(n), np.ones(n),
                                      observation_space=Box(low=-np.ones(1), high=np.ones(1)),
                                      action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                                      gamma=0.9, horizon=10, obj_name="upstream_data")


def test_stage_not_wrapped_in_staticmethod():
    with pytest.raises(ArloTypeError, match=r"Unwrapped.*'stage_function'.*staticmethod"):
        class Unwrapped(DataPreparation):  # noqa: F841
            stage_function = clip_stage


def test_missing_hyperparameter_named_before_work():
    class Clip(DataPreparation):
        stage_function = staticmethod(clip_stage)

        def default_algo_params(self):
            return {"bound": Real(hp_name="bound", current_actual_value=1.0, obj_name="b")}

    block = Clip(metric(), "clip", verbosity=0)
    assert block.learn(train_data=_box_data(), store=False).train_data.get_rewards().max() == 1.0
    block.algo_params = {}  # ARLO scripts assign the member directly
    with pytest.raises(ArloValueError, match=r"'clip'.*\['bound'\] missing from 'algo_params'"):
        block.learn(train_data=_box_data(), store=False)


def test_copy_with_unknown_column_lists_the_valid_ones():
    with pytest.raises(DataSetError, match=r"unknown column\(s\) \['reward'\].*'rewards'.*'observation_space'"):
        _box_data().copy_with(reward=np.zeros(5))


def test_column_length_error_names_the_block():
    @stage(version="1")
    def short_rewards_stage(params, data, env, seed):
        return BlockOutput(obj_name=params["block_obj_name"], train_data=data.copy_with(rewards=np.zeros(2)))

    class ShortRewards(DataPreparation):
        stage_function = staticmethod(short_rewards_stage)

    with pytest.raises(DataSetError, match="'short'.*different lengths"):
        ShortRewards(metric(), "short", verbosity=0).learn(train_data=_box_data(), store=False)


def test_pipeline_file_imports_a_module_beside_it(tmp_path):
    import sys

    from arlo_dag.app.pipeline_file import load_pipeline_file

    folder = tmp_path / "proj"
    folder.mkdir()
    (folder / "my_blocks_beside.py").write_text("N_SAMPLES = 123\n")
    (folder / "pipe.py").write_text(
        "from my_blocks_beside import N_SAMPLES\n"
        "from tests.conftest import make_small_offline_pipeline\n"
        "pipeline = make_small_offline_pipeline(n_samples=N_SAMPLES)\n")
    try:
        pf = load_pipeline_file(str(folder / "pipe.py"))
        gen = pf.pipelines["pipe"].list_of_block_objects[0]
        assert gen.algo_params["n_samples"].current_actual_value == 123
    finally:
        sys.modules.pop("my_blocks_beside", None)
        if str(folder) in sys.path:
            sys.path.remove(str(folder))



def test_stage_reading_a_param_it_was_not_given_names_the_block():
    from arlo_dag.core.errors import ArloValueError

    @stage(version="1")
    def reads_missing_stage(params, data, env, seed):
        return BlockOutput(obj_name=params["block_obj_name"], train_data=data.copy_with(
            rewards=data.get_rewards() * params["scale"]))

    class ReadsMissing(DataPreparation):
        stage_function = staticmethod(reads_missing_stage)

    with pytest.raises(ArloValueError, match="'reads'.*params\\['scale'\\]"):
        ReadsMissing(metric(), "reads", verbosity=0).learn(train_data=_box_data(), store=False)
