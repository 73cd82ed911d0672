"""Signed manifests: an entry that does not verify with the store's key (a configured secret, else the
per-user key file) is never unpickled."""

import json
import os
import pickle
import warnings

import pytest

from arlo_dag.core.errors import CacheError
from arlo_dag.engine.cache import Store, UntrustedEntryWarning
from arlo_dag.engine.output import BlockOutput
from arlo_dag.engine.outputs_io import load_output, save_output
from arlo_dag.engine.store_signing import KEY_FILE_ENV, SECRET_ENV
from tests.helpers.planted import Planted

KEY = "7a" * 32
pytestmark = pytest.mark.usefixtures("store_user")  # a per-user key file, no secret


def _plant(root, marker, secret=None):
    """Write an entry with a valid sha256 manifest whose pickle runs code, as a writer of the cache could
    (``secret`` None: an unsigned manifest)."""
    store = Store(root, secret=secret or "planted", trust_unsigned=True)
    store.put(KEY, {"artefacts.pkl": pickle.dumps(Planted(marker))}, meta={"refs": {}})
    if secret is None:
        path = os.path.join(store._entry_dir(KEY), "manifest.json")
        with open(path) as fh:
            manifest = json.load(fh)
        del manifest["hmac"]
        with open(path, "w") as fh:
            json.dump(manifest, fh)


def test_trusting_unsigned_entries_a_planted_pickle_runs(tmp_path):
    # the threat itself, so that the signed tests below prove something: the explicit way out
    marker = tmp_path / "pwned"
    _plant(str(tmp_path / "cache"), marker)
    with pytest.raises(CacheError):  # os.mkdir returned None: not a BlockOutput, but the code ran
        load_output(Store(str(tmp_path / "cache"), trust_unsigned=True), KEY)
    assert marker.exists()


@pytest.mark.parametrize("planted_with", [None, "someone-elses-secret"])
def test_unsigned_or_wrongly_signed_entry_is_never_unpickled(tmp_path, monkeypatch, planted_with):
    marker = tmp_path / "pwned"
    root = str(tmp_path / "cache")
    _plant(root, marker, secret=planted_with)
    monkeypatch.setenv(SECRET_ENV, "our-secret")
    store = Store(root)
    assert store.signed
    with pytest.warns(UntrustedEntryWarning, match=KEY):
        assert load_output(store, KEY) is None
    assert not marker.exists()
    assert not store.contains(KEY) and [e.trusted for e in store.entries()] == [False]  # listed, never read
    # recomputed and overwritten: the next write replaces it with a signed entry
    save_output(store, KEY, BlockOutput(obj_name="real", extras={"v": 3}), meta={"stage": "s"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out, _ = load_output(store, KEY)
    assert out.extras == {"v": 3} and not marker.exists()
    with open(os.path.join(root, "entries", KEY[:2], KEY, "manifest.json")) as fh:
        assert len(json.load(fh)["hmac"]) == 64


def test_a_signed_manifest_edited_after_signing_is_rejected(tmp_path, monkeypatch):
    monkeypatch.setenv(SECRET_ENV, "our-secret")
    root = str(tmp_path / "cache")
    store = Store(root)
    store.put(KEY, {"artefacts.pkl": b"good"}, meta={"stage": "s"})
    assert store.get(KEY)[0] == {"artefacts.pkl": b"good"}
    # swap the file and fix its checksum in the manifest, keeping the old hmac
    path = os.path.join(root, "entries", KEY[:2], KEY)
    bad = pickle.dumps(Planted(tmp_path / "pwned"))
    with open(os.path.join(path, "artefacts.pkl"), "wb") as fh:
        fh.write(bad)
    with open(os.path.join(path, "manifest.json")) as fh:
        manifest = json.load(fh)
    import hashlib

    manifest["files"]["artefacts.pkl"] = {"size": len(bad), "sha256": hashlib.sha256(bad).hexdigest()}
    with open(os.path.join(path, "manifest.json"), "w") as fh:
        json.dump(manifest, fh)
    with pytest.warns(UntrustedEntryWarning):
        assert load_output(store, KEY) is None
    assert not (tmp_path / "pwned").exists()


def test_key_file_secret_and_its_errors(tmp_path, monkeypatch):
    key_file = tmp_path / "key"
    key_file.write_bytes(b"from-a-file\n")
    key_file.chmod(0o600)
    monkeypatch.setenv(KEY_FILE_ENV, str(key_file))
    root = str(tmp_path / "cache")
    Store(root).put(KEY, {"a": b"1"})
    assert Store(root, secret="from-a-file").get(KEY)[0] == {"a": b"1"}  # the newline is not part of it
    with pytest.warns(UntrustedEntryWarning):
        assert Store(root, secret="another").get(KEY) is None
    key_file.write_bytes(b"")
    with pytest.raises(CacheError, match="empty"):
        Store(root)
    monkeypatch.setenv(KEY_FILE_ENV, str(tmp_path / "absent"))
    with pytest.raises(CacheError, match="absent"):
        Store(root)


def test_signed_store_travels_with_its_secret(tmp_path, monkeypatch):
    monkeypatch.setenv(SECRET_ENV, "our-secret")
    store = Store(str(tmp_path / "cache"))
    store.put(KEY, {"a": b"1"})
    monkeypatch.delenv(SECRET_ENV)  # a worker without the variable
    copy = pickle.loads(pickle.dumps(store))
    assert copy.signed and copy.get(KEY)[0] == {"a": b"1"}
    # without the variable: the per-user key file, another key
    with pytest.warns(UntrustedEntryWarning, match="signed with another key"):
        assert Store(str(tmp_path / "cache")).signed and Store(str(tmp_path / "cache")).get(KEY) is None
