"""TabularDataSet: lossless Parquet round trips (NaN included, to a file object), columns of different
lengths refused, the MushroomRL dataset round trip, space flags that must match."""

import io

import numpy as np
import pytest

from arlo_dag import Box, DataSetError, Discrete, TabularDataSet, read_parquet, write_parquet


def _ds(n=20, nan=False):
    rng = np.random.default_rng(0)
    s = rng.normal(size=(n, 3))
    if nan:
        s[2, 1] = np.nan
    return TabularDataSet.from_arrays(
        s, rng.integers(0, 2, size=(n, 1)), rng.normal(size=n), rng.normal(size=(n, 3)),
        np.zeros(n), (np.arange(n) % 5 == 4).astype(float),
        observation_space=Box(-np.ones(3), np.ones(3)), action_space=Discrete(2), discrete_actions=True,
        discrete_observations=False, gamma=0.9, horizon=5, obj_name="d")


def test_parquet_round_trip_is_lossless_with_nan(tmp_path):
    ds = _ds(nan=True)
    write_parquet(ds, tmp_path / "d.parquet")
    back = read_parquet(tmp_path / "d.parquet")
    assert back == ds
    assert np.isnan(back.get_states()[2, 1])
    assert back.get_actions().dtype == ds.get_actions().dtype
    assert back.info.gamma == 0.9 and back.horizon == 5


def test_columns_of_different_lengths_are_refused():
    with pytest.raises(DataSetError, match="different lengths"):
        TabularDataSet.from_arrays(np.zeros((3, 3)), np.zeros((2, 1)), np.zeros(3), np.zeros((3, 3)), np.zeros(3),
                                   np.zeros(3), observation_space=Box(-np.ones(3), np.ones(3)),
                                   action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                                   gamma=0.9, horizon=5, obj_name="bad")


def test_mushroom_round_trip():
    from mushroom_rl.utils.dataset import parse_dataset

    ds = _ds()
    mush = ds.dataset
    assert len(mush) == 20 and len(mush[0]) == 6
    arrays = parse_dataset(mush)
    np.testing.assert_allclose(arrays[0], ds.get_states())
    again = TabularDataSet(dataset=mush, **{k: v for k, v in ds.meta_kwargs().items()})
    np.testing.assert_allclose(again.get_rewards(), ds.get_rewards())


def test_space_flags_must_match():
    with pytest.raises(DataSetError, match="discrete_actions"):
        TabularDataSet(dataset=None, observation_space=Box(-np.ones(1), np.ones(1)), action_space=Discrete(2),
                       discrete_actions=False, discrete_observations=False, gamma=0.9, horizon=5, obj_name="x")


def test_parquet_to_file_object():
    buf = io.BytesIO()
    write_parquet(_ds(), buf)
    buf.seek(0)
    assert len(read_parquet(buf)) == 20
