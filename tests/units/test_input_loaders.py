"""Input loaders and the tuner's metric / input loader consistency check."""

import os

import pytest

from arlo_dag import (
    ArloValueError,
    LoadDifferentSizeForEachBlock,
    LoadDifferentSizeForEachBlockAndEnv,
    LoadSameEnv,
    LoadSameTrainData,
    LoadUniformSubSampleWithReplacement,
    LoadUniformSubSampleWithReplacementAndEnv,
    SerialExecutor,
    TunerOptuna,
)
from arlo_dag.units.environment import EnvSpec
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_fqi, tunable_offline_pipeline


@pytest.fixture(scope="module")
def data_and_env():
    metric = car_on_hill_metric(3)
    env = car_on_hill_env()
    gen = tunable_offline_pipeline(metric, n_samples=200).list_of_block_objects[0]
    return gen.learn(env=env, store=False, executor=SerialExecutor(progress=False)).train_data, env


def test_flags():
    assert (LoadSameEnv("a").returns_dataset, LoadSameEnv("a").returns_env) == (False, True)
    assert (LoadSameTrainData("a").returns_dataset, LoadSameTrainData("a").returns_env) == (True, False)
    assert LoadUniformSubSampleWithReplacement("a", 5).returns_env is False
    assert LoadUniformSubSampleWithReplacementAndEnv("a", 5).returns_env is True
    assert LoadDifferentSizeForEachBlock("a").returns_env is False
    assert LoadDifferentSizeForEachBlockAndEnv("a").returns_env is True


def test_same_env_and_same_data(data_and_env):
    data, env = data_and_env
    datasets, envs = LoadSameEnv("l").get_input(blocks=[], n_inputs_to_load=3, env=env)
    assert datasets is None and len(envs) == 3 and all(isinstance(e, EnvSpec) for e in envs)
    assert envs[0] == env.to_spec()
    datasets, envs = LoadSameTrainData("l").get_input(blocks=[], n_inputs_to_load=2, train_data=data)
    assert envs is None and len(datasets) == 2 and datasets[0] == data
    with pytest.raises(ArloValueError, match="needs an 'env'"):
        LoadSameEnv("l").get_input(blocks=[], n_inputs_to_load=1)
    with pytest.raises(ArloValueError, match="needs 'train_data'"):
        LoadSameTrainData("l").get_input(blocks=[], n_inputs_to_load=1, env=env)
    with pytest.raises(ArloValueError, match="n_inputs_to_load"):
        LoadSameEnv("l").get_input(blocks=[], n_inputs_to_load=0, env=env)


def test_uniform_subsample(data_and_env):
    data, env = data_and_env
    loader = LoadUniformSubSampleWithReplacementAndEnv("l", single_split_length=150)
    datasets, envs = loader.get_input(blocks=[], n_inputs_to_load=2, train_data=data, env=env, seed=7)
    assert [len(d) for d in datasets] == [150, 150] and len(envs) == 2
    assert datasets[0] != datasets[1]  # two draws
    again, _ = loader.get_input(blocks=[], n_inputs_to_load=2, train_data=data, env=env, seed=7)
    assert again[0] == datasets[0]  # the seed fixes the sub-sample
    rows = {tuple(r) for r in data.get_states()}
    assert all(tuple(r) in rows for r in datasets[0].get_states())
    with pytest.raises(ArloValueError, match="single_split_length"):
        LoadUniformSubSampleWithReplacement("l", single_split_length=0)
    ds, e = LoadUniformSubSampleWithReplacement("l", 10).get_input(blocks=[], n_inputs_to_load=1, train_data=data)
    assert e is None and len(ds[0]) == 10


def test_different_size_for_each_block(data_and_env):
    data, env = data_and_env
    metric = car_on_hill_metric(3)
    blocks = [tunable_fqi(metric, name="a"), tunable_fqi(metric, name="b")]
    blocks[0].n_train_samples = blocks[0].n_train_samples.with_value(120)
    blocks[1].n_train_samples = blocks[1].n_train_samples.with_value(300)
    datasets, envs = LoadDifferentSizeForEachBlockAndEnv("l").get_input(blocks=blocks, n_inputs_to_load=2,
                                                                        train_data=data, env=env, seed=1)
    assert [len(d) for d in datasets] == [120, 300] and len(envs) == 2
    with pytest.raises(ArloValueError, match="one block per input"):
        LoadDifferentSizeForEachBlock("l").get_input(blocks=blocks, n_inputs_to_load=3, train_data=data)
    from stages import FeatureEngineeringIdentity

    with pytest.raises(ArloValueError, match="n_train_samples"):
        LoadDifferentSizeForEachBlock("l").get_input(blocks=[FeatureEngineeringIdentity(metric, "fe")],
                                                     n_inputs_to_load=1, train_data=data)


def test_metric_inconsistent_with_loader_is_refused_before_any_trial(tmp_path, data_and_env):
    data, env = data_and_env
    metric = car_on_hill_metric(3)  # DiscountedReward needs an environment
    tuner = TunerOptuna(block_to_opt=tunable_fqi(metric), eval_metric=metric,
                        input_loader=LoadSameTrainData("same_data"), obj_name="bad", n_trials=2,
                        run_dir=str(tmp_path / "run"), verbosity=0)
    assert tuner.is_metric_consistent_with_input_loader() is False
    with pytest.raises(ArloValueError, match="needs an environment.*same_data"):
        tuner.tune(train_data=data, env=env, store=str(tmp_path / "store"))
    assert not os.path.exists(tmp_path / "run")
    good = TunerOptuna(block_to_opt=tunable_fqi(metric), eval_metric=metric,
                       input_loader=LoadUniformSubSampleWithReplacementAndEnv("l", 100), obj_name="good",
                       n_trials=1, run_dir=str(tmp_path / "run2"), verbosity=0)
    assert good.is_metric_consistent_with_input_loader() is True
