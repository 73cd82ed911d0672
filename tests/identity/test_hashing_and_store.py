"""Content hashing (equal values hash equal, across runs too; an unhashable value is reported) and the store's
basic integrity: truncated, corrupted and half-written entries, an fsspec memory URL."""

import os
import subprocess
import sys

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor

from arlo_dag import Store
from arlo_dag.identity import hash_value
from arlo_dag.identity.hashing import Unhashable


def test_hash_is_content_based():
    a = hash_value({"x": np.arange(3.0), "y": [1, "a", None], "est": ExtraTreesRegressor(n_estimators=3)})
    b = hash_value({"x": np.arange(3.0), "y": [1, "a", None], "est": ExtraTreesRegressor(n_estimators=3)})
    assert a == b
    # a dict's insertion order is part of it (a stage may iterate it)
    assert a != hash_value({"y": [1, "a", None], "x": np.arange(3.0), "est": ExtraTreesRegressor(n_estimators=3)})
    assert a != hash_value({"x": np.arange(3.0), "y": [1, "a", None], "est": ExtraTreesRegressor(n_estimators=4)})
    assert hash_value(np.zeros(3, dtype=np.float32)) != hash_value(np.zeros(3, dtype=np.float64))
    assert hash_value(1) != hash_value(1.0)


@pytest.mark.slow
def test_class_defined_in_main_hashes_the_same_across_runs(tmp_path):
    script = tmp_path / "s.py"
    script.write_text(
        "from arlo_dag import hash_value\n"
        "if __name__ == '__main__':\n"
        "    class MyNet:\n"
        "        def forward(self, x):\n"
        "            return x\n"
        "    print(hash_value({'net': MyNet}))\n")
    outs = {subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True).stdout
            for _ in range(2)}
    assert len(outs) == 1


def test_unhashable_value_is_reported():
    import threading
    import zlib

    with pytest.raises(Unhashable):
        hash_value(zlib.compressobj())  # its state lives in C
    assert hash_value(threading.Lock()) == hash_value(threading.Lock())  # a lock never changes a result


def test_store_detects_truncated_and_corrupted_entries(tmp_path):
    store = Store(str(tmp_path))
    store.put("ab" * 32, {"a.bin": b"hello world"}, meta={"stage": "t"})
    files, manifest = store.get("ab" * 32)
    assert files["a.bin"] == b"hello world" and manifest["meta"]["stage"] == "t"
    path = os.path.join(str(tmp_path), "entries", "ab", "ab" * 32, "a.bin")
    with open(path, "wb") as fh:
        fh.write(b"hello")  # truncated
    assert store.get("ab" * 32) is None
    assert not store.contains("ab" * 32)  # the bad entry was removed
    store.put("cd" * 32, {"a.bin": b"12345"})
    with open(os.path.join(str(tmp_path), "entries", "cd", "cd" * 32, "a.bin"), "wb") as fh:
        fh.write(b"54321")  # same size, different bytes
    assert store.get("cd" * 32) is None


def test_half_written_entry_without_manifest_is_invisible(tmp_path):
    store = Store(str(tmp_path))
    half = tmp_path / "entries" / "ef" / ("ef" * 32)
    half.mkdir(parents=True)
    (half / "artefacts.pkl").write_bytes(b"partial")
    assert store.get("ef" * 32) is None and store.entries() == []


def test_store_over_fsspec_memory_url():
    store = Store("memory://arlo-test-store")
    store.put("12" * 32, {"x": b"abc"})
    assert store.get("12" * 32)[0]["x"] == b"abc"
    assert len(store.entries()) == 1
    store.clear()
    assert store.entries() == []


def test_a_path_hashes_by_the_path_it_names_not_by_its_filled_caches(tmp_path):
    import pathlib

    folder = pathlib.Path(tmp_path)
    before = hash_value(folder)
    list(folder.iterdir()), str(folder / "x"), hash(folder), folder.parts  # fills pathlib's lazy caches
    (folder / "x").write_text("1")
    assert hash_value(folder) == before
    assert hash_value(pathlib.Path("/a")) != hash_value(pathlib.Path("/b"))
    assert hash_value(pathlib.PurePosixPath("/a")) != hash_value(pathlib.Path("/a")) != hash_value("/a")
