"""Datasets in and out: the Minari / D4RL layout, Minari and HDF5 files, ``export``, boolean flags."""

import io
import warnings

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from arlo_dag import (
    DataSetError,
    Discrete,
    Store,
    TabularDataSet,
    read_hdf5,
    read_minari,
    read_parquet,
    write_hdf5,
    write_minari,
    write_parquet,
)
from arlo_dag.app.cli import main


def _episodes():
    rng = np.random.default_rng(0)
    return dict(observations=[rng.normal(size=(6, 2)), rng.normal(size=(4, 2))],
                actions=[rng.integers(0, 3, size=5), rng.integers(0, 3, size=3)],
                rewards=[rng.normal(size=5), rng.normal(size=3)],
                terminations=[np.array([0, 0, 0, 0, 1], bool), np.zeros(3, bool)],
                truncations=[np.zeros(5, bool), np.array([0, 0, 1], bool)])


def _ds():
    return TabularDataSet.from_episodes(**_episodes(), action_space=Discrete(3), gamma=0.9, obj_name="eps")


def test_from_episodes_to_episodes_round_trip():
    eps = _episodes()
    ds = _ds()
    assert len(ds) == 8 and ds.horizon == 5
    assert ds.get_absorbing().dtype == bool and ds.get_episode_terminals().dtype == bool
    assert ds.get_absorbing().tolist() == [False] * 4 + [True] + [False] * 3
    assert ds.get_episode_terminals().tolist() == [False] * 4 + [True] + [False, False, True]
    np.testing.assert_array_equal(ds.get_next_states()[:5], eps["observations"][0][1:])
    back = ds.to_episodes()
    assert len(back) == 2
    for got, obs, act in zip(back, eps["observations"], eps["actions"]):
        np.testing.assert_array_equal(got["observations"], obs)
        np.testing.assert_array_equal(got["actions"], act)
    assert back[1]["truncations"].tolist() == [False, False, True]
    again = TabularDataSet.from_episodes(**ds.to_episodes(flat=True), action_space=Discrete(3), gamma=0.9,
                                         horizon=5, obj_name="eps")
    assert again == ds


def test_flat_d4rl_without_next_observations_drops_timeouts():
    obs = np.arange(10.0).reshape(10, 1)
    ds = TabularDataSet.from_episodes(observations=obs, actions=np.zeros(10), rewards=np.ones(10),
                                      terminations=np.arange(10) == 3, truncations=np.arange(10) == 7, gamma=0.9)
    assert ds.get_states().ravel().tolist() == [0, 1, 2, 3, 4, 5, 6, 8]
    assert ds.get_next_states().ravel().tolist() == [1, 2, 3, 4, 5, 6, 7, 9]
    assert ds.get_absorbing().tolist() == [False, False, False, True, False, False, False, False]
    assert ds.get_episode_terminals().tolist() == [False, False, False, True, False, False, True, True]


def test_episode_layout_checks():
    eps = _episodes()
    eps["observations"][0] = eps["observations"][0][:-1]  # T observations for T rewards
    with pytest.raises(DataSetError, match="one more observation than steps"):
        TabularDataSet.from_episodes(**eps)
    with pytest.raises(DataSetError, match="booleans"):
        TabularDataSet.from_episodes(observations=np.zeros((3, 1)), actions=np.zeros(3), rewards=np.zeros(3),
                                     terminations=np.array([0, 2, 0]))
    ds = _ds()
    scrambled = ds.copy_with(next_states=ds.get_next_states()[::-1].copy())
    with pytest.raises(DataSetError, match="not episodes.*flat=True"):
        scrambled.to_episodes()
    assert len(scrambled.to_episodes(flat=True)["rewards"]) == 8


def test_flags_are_booleans_and_old_float_entries_still_read():
    ds = _ds()
    buf = io.BytesIO()
    write_parquet(ds, buf)
    table = pq.read_table(io.BytesIO(buf.getvalue()))
    assert table.schema.field("absorbing").type == pa.bool_()
    # an entry written before: float64 flags (and float64 in the metadata)
    meta = table.schema.metadata
    raw = meta[b"arlo_dag.tabular_dataset"].decode().replace('"|b1"', '"<f8"')
    old = table.set_column(table.schema.get_field_index("absorbing"), "absorbing",
                           pa.array(ds.get_absorbing().astype(float)))
    old = old.set_column(old.schema.get_field_index("last"), "last", pa.array(ds.get_episode_terminals().astype(float)))
    old = old.replace_schema_metadata({**meta, b"arlo_dag.tabular_dataset": raw.encode()})
    out = io.BytesIO()
    pq.write_table(old, out)
    out.seek(0)
    back = read_parquet(out)
    assert back.get_absorbing().dtype == bool and back == ds
    with pytest.raises(DataSetError, match="booleans"):
        ds.copy_with(absorbing=np.full(len(ds), 0.5))
    kept = ds.copy_with(last=np.where(np.arange(len(ds)) == 0, np.nan, 0.0))  # missing flags: for imputers to refuse
    assert kept.get_episode_terminals().dtype == float


def test_hdf5_round_trip_and_d4rl_keys(tmp_path):
    import h5py

    ds = _ds()
    write_hdf5(ds, tmp_path / "d.h5")
    with h5py.File(tmp_path / "d.h5") as fh:
        assert {"observations", "actions", "rewards", "next_observations", "terminations", "truncations"} <= set(fh)
        assert fh["terminations"].dtype == bool
    assert read_hdf5(tmp_path / "d.h5") == ds
    with h5py.File(tmp_path / "d4rl.h5", "w") as fh:  # a D4RL file: terminals/timeouts, no next observations
        fh["observations"] = np.arange(6.0).reshape(6, 1)
        fh["actions"] = np.zeros((6, 1))
        fh["rewards"] = np.ones(6)
        fh["terminals"] = np.array([0, 0, 1, 0, 0, 0], bool)
        fh["timeouts"] = np.zeros(6, bool)
    d4rl = read_hdf5(tmp_path / "d4rl.h5")
    assert len(d4rl) == 5 and d4rl.get_absorbing().tolist() == [False, False, True, False, False]
    assert d4rl.obj_name == "d4rl" and d4rl.gamma == 0.99
    with h5py.File(tmp_path / "bad.h5", "w") as fh:
        fh["x"] = np.zeros(3)
    with pytest.raises(DataSetError, match="lacks the D4RL key"):
        read_hdf5(tmp_path / "bad.h5")


def test_minari_round_trip_in_a_local_folder(tmp_path, monkeypatch):
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    ds = _ds()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari asks for an author, a description...
        written = write_minari(ds, "arlo/test/tiny-v0")
    assert written.total_episodes == 2 and written.total_steps == 8
    assert "arlo/test/tiny-v0" in minari.list_local_datasets()
    back = read_minari("arlo/test/tiny-v0", gamma=0.9, obj_name="eps")
    assert back == ds
    with pytest.raises(DataSetError, match="never downloads"):
        read_minari("arlo/test/absent-v0")


@pytest.mark.slow
def test_export_by_stage_name_and_by_key(tmp_path, small_pipeline, capsys):
    from stages import BaseCarOnHill

    store = Store(str(tmp_path / "c"))
    pipe = small_pipeline(n_samples=60, name="exported")
    pipe.learn(env=BaseCarOnHill(obj_name="e", verbosity=0), store=store)
    assert main(["export", "gen", str(tmp_path / "gen.parquet"), "--cache-dir", store.root]) == 0
    got = read_parquet(tmp_path / "gen.parquet")
    assert len(got) == 60 and got.get_absorbing().dtype == bool
    key = pipe.last_run.records[1].key  # the identity data preparation: its dataset is held by reference
    assert main(["export", key[:12], str(tmp_path / "prep.h5"), "--cache-dir", store.root]) == 0
    assert read_hdf5(tmp_path / "prep.h5") == got
    assert main(["export", "nope", str(tmp_path / "x.parquet"), "--cache-dir", store.root]) == 2
    assert "recorded" in capsys.readouterr().err
    assert main(["export", "gen", str(tmp_path / "x.csv"), "--cache-dir", store.root]) == 2
