"""Imputation blocks: every NaN filled, every other value untouched, flags never imputed."""

import io

import numpy as np
import pytest

from arlo_dag import (
    Box,
    CapabilityError,
    DataSetError,
    Discrete,
    Integer,
    OfflineRLPipeline,
    SomeSpecificMetric,
    TabularDataSet,
    read_parquet,
    write_parquet,
)
from stages import (
    LQG,
    DataGenerationRandomUniformPolicy,
    DataPreparation1NNImputation,
    DataPreparationIdentity,
    DataPreparationMeanImputation,
    FeatureEngineeringIdentity,
)

METRIC = SomeSpecificMetric(obj_name="none")


def box_data(n=60, seed=0, nan_fraction=0.1):
    """A Box/Box dataset (3-d states, 2-d actions) with NaN sprinkled in states, actions, rewards,
    next states; the flags have none."""
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(n, 3))
    next_states = states + 0.1 * rng.normal(size=(n, 3))
    actions = rng.uniform(-1, 1, size=(n, 2))
    rewards = rng.normal(size=n)
    for arr in (states, next_states, actions, rewards):
        mask = rng.random(arr.shape) < nan_fraction
        arr[mask] = np.nan
    absorbing, last = np.zeros(n), np.zeros(n)
    last[9::10] = 1.0
    return TabularDataSet.from_arrays(
        states, actions, rewards, next_states, absorbing, last, observation_space=Box(-np.inf * np.ones(3),
                                                                                      np.inf * np.ones(3)),
        action_space=Box(-np.ones(2), np.ones(2)), discrete_actions=False, discrete_observations=False, gamma=0.9,
        horizon=10, obj_name="d")


def discrete_action_data(n=40, seed=1):
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(n, 2))
    states[rng.random(states.shape) < 0.1] = np.nan
    return TabularDataSet.from_arrays(
        states, rng.integers(0, 2, size=(n, 1)), rng.normal(size=n), rng.normal(size=(n, 2)), np.zeros(n),
        np.zeros(n), observation_space=Box(-np.inf * np.ones(2), np.inf * np.ones(2)), action_space=Discrete(2),
        discrete_actions=True, discrete_observations=False, gamma=0.9, horizon=10, obj_name="dd")


def blocks():
    return [DataPreparation1NNImputation(METRIC, "knn"), DataPreparationMeanImputation(METRIC, "mean")]


def assert_filled_and_untouched(before, after):
    for name in ("states", "actions", "rewards", "next_states"):
        old, new = before.columns[name], after.columns[name]
        mask = np.isnan(old)
        assert not np.isnan(new).any(), name
        assert np.array_equal(new[~mask], old[~mask]), name
        assert new.dtype == old.dtype
    for name in ("absorbing", "last"):
        assert np.array_equal(before.columns[name], after.columns[name])


@pytest.mark.parametrize("block", blocks(), ids=["knn", "mean"])
def test_every_nan_filled_and_other_values_untouched(block):
    data = box_data()
    assert np.isnan(data.get_states()).any()
    out = block.learn(train_data=data, store=False).train_data
    assert_filled_and_untouched(data, out)
    assert np.isnan(data.get_states()).any()  # the input is not mutated


def test_mean_imputation_uses_the_feature_mean():
    data = box_data()
    out = DataPreparationMeanImputation(METRIC, "mean").learn(train_data=data, store=False).train_data
    states = data.get_states()
    for j in range(3):
        missing = np.isnan(states[:, j])
        assert np.allclose(out.get_states()[missing, j], np.nanmean(states[:, j]))


def test_1nn_imputation_copies_the_nearest_sample():
    # two clusters of states; a NaN in a state is filled from the sample of its own cluster
    n = 20
    states = np.vstack([np.full((n // 2, 2), 0.0), np.full((n // 2, 2), 10.0)])
    states += np.arange(n)[:, None] * 1e-3
    next_states = states.copy()
    states[3, 1] = np.nan
    states[15, 0] = np.nan
    data = TabularDataSet.from_arrays(
        states, np.zeros((n, 1)), np.zeros(n), next_states, np.zeros(n), np.zeros(n),
        observation_space=Box(-100 * np.ones(2), 100 * np.ones(2)), action_space=Box(-np.ones(1), np.ones(1)),
        discrete_actions=False, discrete_observations=False, gamma=0.9, horizon=10, obj_name="c")
    out = DataPreparation1NNImputation(METRIC, "knn").learn(train_data=data, store=False).train_data
    assert abs(out.get_states()[3, 1]) < 1  # from the first cluster
    assert out.get_states()[15, 0] > 9  # from the second cluster


def test_1nn_works_with_discrete_actions():
    data = discrete_action_data()
    out = DataPreparation1NNImputation(METRIC, "knn").learn(train_data=data, store=False).train_data
    assert not np.isnan(out.get_states()).any()
    assert out.get_actions().dtype == data.get_actions().dtype
    assert np.array_equal(out.get_actions(), data.get_actions())


def test_dataset_without_nan_passes_through_unchanged():
    data = box_data(nan_fraction=0.0)
    for block in blocks():
        assert block.learn(train_data=data, store=False).train_data is data


@pytest.mark.parametrize("block", blocks(), ids=["knn", "mean"])
def test_imputed_dataset_survives_parquet(block, tmp_path):
    data = box_data()
    buf = io.BytesIO()
    write_parquet(data, buf)
    buf.seek(0)
    reread = read_parquet(buf)
    assert np.isnan(reread.get_states()).sum() == np.isnan(data.get_states()).sum()  # NaN kept in Parquet
    out = block.learn(train_data=reread, store=False).train_data
    path = tmp_path / "imputed.parquet"
    write_parquet(out, str(path))
    assert read_parquet(str(path)) == out
    assert_filled_and_untouched(data, out)


# -- bad input, before work --------------------------------------------------------------------------------------
@pytest.mark.parametrize("flag", ["absorbing", "last"])
@pytest.mark.parametrize("block", blocks(), ids=["knn", "mean"])
def test_nan_in_flags_is_refused(block, flag):
    data = box_data()
    flags = data.columns[flag].astype(float)  # flags are booleans: NaN (missing) needs floats
    flags[4] = np.nan
    bad = data.copy_with(**{flag: flags})
    with pytest.raises(DataSetError, match=f"'{flag}' flags"):
        block.learn(train_data=bad, store=False)


def test_all_missing_dimension_is_refused():
    data = box_data()
    states = data.get_states().copy()
    states[:, 1] = np.nan
    with pytest.raises(DataSetError, match="missing in every sample"):
        DataPreparationMeanImputation(METRIC, "mean").learn(train_data=data.copy_with(states=states), store=False)


def test_mean_imputation_refuses_discrete_spaces():
    with pytest.raises(CapabilityError, match="Discrete action"):
        DataPreparationMeanImputation(METRIC, "mean").learn(train_data=discrete_action_data(), store=False)


def test_needs_a_dataset():
    with pytest.raises(ValueError):
        DataPreparation1NNImputation(METRIC, "knn").learn(env=LQG(obj_name="lqg"), store=False)


# -- store ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [lambda: DataPreparation1NNImputation(METRIC, "prep"),
                                  lambda: DataPreparationMeanImputation(METRIC, "prep")], ids=["knn", "mean"])
def test_round_trip_through_store(make, store):
    data = box_data()
    first = make().learn(train_data=data, store=store)
    block = make()
    second = block.learn(train_data=data, store=store)
    assert [r.status for r in block.last_run.records] == ["hit"]
    assert second.train_data == first.train_data
    assert not np.isnan(second.train_data.get_states()).any()


def test_swap_of_imputation_block_reuses_upstream(store):
    env = LQG(obj_name="lqg", A=np.eye(2), B=np.eye(2), Q=np.eye(2), R=np.eye(2), env_noise=0.1 * np.eye(2),
              controller_noise=np.eye(2))

    def pipeline(prep):
        gen = DataGenerationRandomUniformPolicy(
            eval_metric=METRIC, obj_name="gen",
            algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=100, obj_name="n")})
        blocks = [gen, prep, FeatureEngineeringIdentity(METRIC, "fe")]
        return OfflineRLPipeline(list_of_block_objects=blocks, eval_metric=METRIC, obj_name="p")

    first = pipeline(DataPreparationIdentity(METRIC, "prep"))
    first.learn(env=env, store=store, progress=False)
    for prep in (DataPreparation1NNImputation(METRIC, "prep"), DataPreparationMeanImputation(METRIC, "prep")):
        swapped = pipeline(prep)
        swapped.learn(env=env, store=store, progress=False)
        assert [r.status for r in swapped.last_run.records] == ["hit", "miss", "miss"]
