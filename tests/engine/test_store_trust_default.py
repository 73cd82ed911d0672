"""Trust by default: every manifest is signed with a per-user key file, an entry planted in a shared folder
or bucket (of any format: pickle, skops, an estimator's JSON state, safetensors, a budget point) is never read, and its stage is
recomputed with a warning naming it, while a user's own entries still hit."""

import importlib.util
import json
import os
import pickle
import stat
import warnings

import numpy as np
import pytest

from arlo_dag.app.cli import main
from arlo_dag.core.errors import CacheError
from arlo_dag.engine import safe_formats
from arlo_dag.engine.cache import Store, UntrustedEntryWarning
from arlo_dag.engine.continuation import Budget, latest_point, onward, point_key
from arlo_dag.engine.outputs_io import load_output
from arlo_dag.engine.point_sink import encode_state
from arlo_dag.engine.store_signing import KEY_FILE_ENV, SECRET_ENV, KeyFileWarning, default_key_file, resolve_secret
from arlo_dag.engine.store_trust import UntrustedStoreWarning, refused
from tests.engine.test_store_s3 import s3, s3_endpoint  # noqa: F401 - the moto_server fixtures
from tests.helpers.continuation_helpers import car, fqi_pipeline
from tests.helpers.planted import Planted

KEY = "3c" * 32
pytestmark = pytest.mark.usefixtures("store_user")  # a per-user key file, no secret
HAS_S3 = importlib.util.find_spec("moto") is not None and importlib.util.find_spec("s3fs") is not None


def _planted_files(kind, marker):
    """An entry's files of format ``kind``, as a writer of the store could make them."""
    if kind == "pickle":
        return {"artefacts.pkl": pickle.dumps(Planted(marker))}
    if kind == "skops":  # an estimator whose state holds a generator: written by skops
        from sklearn.linear_model import SGDRegressor

        model = SGDRegressor(random_state=np.random.RandomState(0), max_iter=5, tol=None).fit(np.eye(3),
                                                                                           np.arange(3.0))
        files = safe_formats.encode({"model": model}, "artefacts")
        assert "artefacts.0.skops" in files
        return {**files, "artefacts.pkl": pickle.dumps(Planted(marker))}  # a skeleton that runs code
    if kind == "sklearn-json":  # an estimator of plain values and arrays: its state as JSON
        from sklearn.linear_model import LinearRegression

        model = LinearRegression().fit(np.eye(3), np.arange(3.0))
        files = safe_formats.encode({"model": model}, "artefacts")
        assert "artefacts.0.sklearn.json" in files
        return {**files, "artefacts.pkl": pickle.dumps(Planted(marker))}
    if kind == "safetensors":
        import torch

        files = safe_formats.encode([torch.ones(3)], "artefacts")
        assert "artefacts.safetensors" in files
        return {**files, "artefacts.pkl": pickle.dumps(Planted(marker))}
    raise AssertionError(kind)


def _plant(root, key, files, meta, signed_with=None, storage_options=None):
    """Write an entry as someone else would: unsigned (``signed_with`` None) or signed with their key."""
    store = Store(root, storage_options=storage_options, secret=signed_with or "mallory", trust_unsigned=True)
    store.put(key, files, meta=meta)
    if signed_with is None:
        path = f"{store._entry_dir(key)}/manifest.json"
        manifest = json.loads(store.fs.cat_file(path))
        del manifest["hmac"]
        store.fs.pipe_file(path, json.dumps(manifest).encode())
    return store


def _backend(request, tmp_path, where):
    if where == "local":
        shared = tmp_path / "shared"
        return str(shared), None
    if not HAS_S3:
        pytest.skip("needs the test extra: moto[server] and s3fs")
    root, opts, _fs = request.getfixturevalue("s3")
    return root, opts


@pytest.mark.slow
@pytest.mark.parametrize("where", ["local", pytest.param("s3", marks=pytest.mark.s3)])
@pytest.mark.parametrize("kind", ["pickle", "skops", "sklearn-json", "safetensors"])
@pytest.mark.parametrize("signed_with", [None, "mallory"], ids=["unsigned", "other-key"])
def test_a_planted_entry_of_any_format_is_never_read(request, tmp_path, where, kind, signed_with):
    root, opts = _backend(request, tmp_path, where)
    marker = tmp_path / "pwned"
    _plant(root, KEY, _planted_files(kind, marker), {"stage": "fqi", "refs": {}}, signed_with, opts)
    store = Store(root, storage_options=opts)
    before = refused(store)
    reason = "unsigned" if signed_with is None else "signed with another key"
    with pytest.warns(UntrustedEntryWarning, match=f"{KEY}.*'fqi'.*{reason}"):
        assert load_output(store, KEY) is None
    assert not marker.exists() and refused(store) == before + 1
    [listed] = store.entries()  # listed and counted (the size cap evicts it), never read
    assert listed.key == KEY and not listed.trusted


@pytest.mark.slow
@pytest.mark.parametrize("where", ["local", pytest.param("s3", marks=pytest.mark.s3)])
def test_a_planted_budget_point_is_passed_over_for_the_users_own(request, tmp_path, where):
    root, opts = _backend(request, tmp_path, where)
    store = Store(root, storage_options=opts)
    budget = Budget(name="n_iterations", value=9, family="f" * 64)
    mine = encode_state(onward({"targets": [np.arange(4.0)], "rng": {"numpy": np.random.get_state()}}))
    assert sorted(mine) == ["state.json", "state.npz"]  # no pickle in an FQI point
    marker = tmp_path / "pwned"
    for value, files, planted in ((3, mine, False), (5, {"state.pkl": pickle.dumps(Planted(marker))}, True)):
        meta = {"stage": f"fqi @n_iterations={value}",
                "continuation": {"family": budget.family, "value": value, "onward": True}}
        (_plant(root, point_key(budget.family, value), files, meta, None, opts) if planted else
         store.put(point_key(budget.family, value), files, meta=meta))
        store.fs.makedirs(store.aux_path("points", "ff", budget.family), exist_ok=True)
        store.fs.pipe_file(store.aux_path("points", "ff", budget.family, f"{value}.onward"), b"")
    with pytest.warns(UntrustedEntryWarning, match=point_key(budget.family, 5)):
        found = latest_point(store, budget)
    assert found.value == 3 and np.array_equal(found.state["targets"][0], np.arange(4.0))
    assert not marker.exists()


def _learn(store):
    pipe = fqi_pipeline(2)
    pipe.learn(env=car(), store=store, progress=False)
    return {r.name: r for r in pipe.last_run.records}


@pytest.mark.slow
def test_a_pipeline_recomputes_a_planted_stage_and_keeps_hitting_its_own(tmp_path):
    shared = str(tmp_path / "shared")
    first = _learn(Store(shared))
    assert all(r.status == "miss" for r in first.values())
    with warnings.catch_warnings():
        warnings.simplefilter("error", UntrustedEntryWarning)
        again = _learn(Store(shared))  # the user's own entries: hits, nothing refused
    assert all(r.status == "hit" for r in again.values())
    fqi_key = first["1:fqi"].key
    # the stored files: no pickle for the dataset, the arrays or the forest
    formats = {n: i["format"] for e in Store(shared).entries() for n, i in Store(shared).manifest(e.key)["files"].items()}
    assert formats["train_data.parquet"] == "parquet" and any(n.endswith(".sklearn.json") for n in formats)
    assert all(not n.endswith(".pkl") or n == "artefacts.pkl" for n in formats)
    # someone who can write the folder replaces the FQI entry with a pickle that runs code
    marker = tmp_path / "pwned"
    Store(shared).delete(fqi_key)
    _plant(shared, fqi_key, {"artefacts.pkl": pickle.dumps(Planted(marker))}, {"stage": "1:fqi", "refs": {}})
    with pytest.warns(UntrustedEntryWarning, match=fqi_key):
        third = _learn(Store(shared))
    assert not marker.exists()
    assert third["0:gen"].status == "hit" and third["1:fqi"].status == "miss"
    assert "not trusted" in third["1:fqi"].reason  # in the record, which comes back from a Dask worker too
    assert all(r.status == "hit" for r in _learn(Store(shared)).values())  # recomputed and overwritten


def test_the_per_user_key_file_and_the_variables(tmp_path, monkeypatch):
    path = default_key_file()
    assert path == str(tmp_path / "alice-config" / "arlo_dag" / "cache.key") and not os.path.exists(path)
    secret = resolve_secret()
    assert os.path.exists(path) and stat.S_IMODE(os.stat(path).st_mode) == 0o600 and len(secret) == 64
    assert resolve_secret() == secret  # created once
    os.chmod(path, 0o644)
    with pytest.warns(KeyFileWarning, match="mode 644"):
        Store(str(tmp_path / "c"))
    monkeypatch.setenv(SECRET_ENV, "")
    with pytest.raises(CacheError, match=r"ARLO_DAG_CACHE_SECRET is set but empty"):
        Store(str(tmp_path / "c"))
    monkeypatch.delenv(SECRET_ENV)
    other = tmp_path / "team.key"
    other.write_text("team-secret\n")
    other.chmod(0o640)
    monkeypatch.setenv(KEY_FILE_ENV, str(other))
    assert resolve_secret() == b"team-secret"
    monkeypatch.setenv(KEY_FILE_ENV, "")
    with pytest.raises(CacheError, match="set but empty"):
        resolve_secret()


def test_cache_init_shared_writes_a_team_key(tmp_path, capsys, monkeypatch):
    team = tmp_path / "team"
    team.mkdir()
    assert main(["cache", "init", "--shared", str(team), "--cache-dir", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    key_file = team / "arlo_dag_cache.key"
    assert f"export {KEY_FILE_ENV}={key_file}" in out and stat.S_IMODE(key_file.stat().st_mode) == 0o640
    monkeypatch.setenv(KEY_FILE_ENV, str(key_file))
    Store(str(tmp_path / "c")).put(KEY, {"a": b"1"})
    assert Store(str(tmp_path / "c")).get(KEY)[0] == {"a": b"1"}  # a teammate with the same file
    assert main(["cache", "init", "--shared", str(tmp_path / "c" / "k"), "--cache-dir", str(tmp_path / "c")]) == 2
    assert "inside the store" in capsys.readouterr().err


def test_a_folder_others_can_write_is_named(tmp_path):
    shared = tmp_path / "open"
    shared.mkdir()
    os.chmod(shared, 0o777)
    with pytest.warns(UntrustedStoreWarning, match=f"{shared}.*writable by its group and others"):
        Store(str(shared))
    assert Store(str(shared), trust_unsigned=True).trust_unsigned  # warned once per process and folder
    if os.geteuid() == 0:  # a folder owned by another user
        theirs = tmp_path / "theirs"
        theirs.mkdir()
        os.chown(theirs, 65534, 65534)
        with pytest.warns(UntrustedStoreWarning, match="owned by .*uid 65534"):
            Store(str(theirs))


def test_trust_unsigned_store_on_the_command_line(tmp_path, capsys):
    root = str(tmp_path / "shared")
    _plant(root, KEY, {"a.bin": b"1"}, {"stage": "theirs"})
    assert main(["cache", "ls", "--cache-dir", root]) == 0
    assert "!" in capsys.readouterr().out  # listed, marked untrusted
    assert main(["cache", "ls", "--cache-dir", root, "--trust-unsigned-store"]) == 0
    out = capsys.readouterr().out
    assert "theirs" in out and "untrusted" not in out


@pytest.mark.slow
def test_the_run_summary_counts_refused_entries(tmp_path, capsys):
    shared, pipeline_file = str(tmp_path / "shared"), tmp_path / "pipe.py"
    pipeline_file.write_text("from tests.helpers.continuation_helpers import car, fqi_pipeline\n"
                             "env = car()\npipeline = fqi_pipeline(2)\n")
    run = ["run", str(pipeline_file), "--cache-dir", shared, "--no-progress", "--verbosity", "0"]
    assert main([*run, "--run-dir", str(tmp_path / "r1")]) == 0
    fqi_key = next(e.key for e in Store(shared).entries() if e.stage.endswith("(fqi)") and e.kind == "models")
    Store(shared).delete(fqi_key)
    _plant(shared, fqi_key, {"artefacts.pkl": pickle.dumps(Planted(tmp_path / "pwned"))}, {"stage": "fqi"})
    capsys.readouterr()
    with pytest.warns(UntrustedEntryWarning):
        assert main([*run, "--run-dir", str(tmp_path / "r2")]) == 0
    assert "refused 1 untrusted store entry" in capsys.readouterr().out and not (tmp_path / "pwned").exists()
    with open(tmp_path / "r2" / "results.json") as fh:
        assert json.load(fh)["store"]["refused"] == 1
