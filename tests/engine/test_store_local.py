"""The store on a local disk: repair of broken entries, concurrent writers, failed writes, killed
writers, unloadable entries, and the writability check before the first stage."""

import errno
import importlib
import json
import multiprocessing
import os
import pickle
import random
import signal
import subprocess
import sys
import textwrap

import pytest

import arlo_dag.engine.cache as cache_module
from arlo_dag import Store
from arlo_dag.core.errors import CacheError
from arlo_dag.engine.cache import CacheEntryUnreadableError
from arlo_dag.engine.output import BlockOutput
from arlo_dag.engine.outputs_io import load_output, save_output

KEY = "ab" * 32


def _entry(root, key=KEY):
    return os.path.join(str(root), "entries", key[:2], key)


def _tmp_leftovers(root):
    tmp = os.path.join(str(root), "tmp")
    return sorted(os.listdir(tmp)) if os.path.isdir(tmp) else []


@pytest.mark.parametrize("damage", ["missing", "corrupt", "not_json_object", "other_key"])
def test_entry_with_a_damaged_manifest_is_replaced_by_the_next_write(tmp_path, damage):
    store = Store(str(tmp_path))
    store.put(KEY, {"a.bin": b"old"})
    manifest = os.path.join(_entry(tmp_path), "manifest.json")
    if damage == "missing":
        os.remove(manifest)
    elif damage == "corrupt":
        with open(manifest, "r+b") as fh:
            fh.truncate(10)
    elif damage == "not_json_object":
        with open(manifest, "w") as fh:
            fh.write("[1, 2]")
    else:
        with open(manifest) as fh:
            m = json.load(fh)
        m["key"] = "cd" * 32
        with open(manifest, "w") as fh:
            json.dump(m, fh)
    assert store.get(KEY) is None and not store.contains(KEY)
    store.put(KEY, {"a.bin": b"new", "b.bin": b"more"})
    files, manifest_read = store.get(KEY)
    assert files == {"a.bin": b"new", "b.bin": b"more"} and manifest_read["key"] == KEY
    assert _tmp_leftovers(tmp_path) == []  # the broken directory went to the trash and was removed
    assert len(store.entries()) == 1


def test_a_valid_existing_entry_is_kept(tmp_path):
    store = Store(str(tmp_path))
    store.put(KEY, {"a.bin": b"first"})
    store.put(KEY, {"a.bin": b"second"})
    assert store.get(KEY)[0]["a.bin"] == b"first"
    assert _tmp_leftovers(tmp_path) == []


def _concurrent_put(root, i, barrier):
    store = Store(root)
    barrier.wait()
    store.put(KEY, {"a.bin": f"writer {i}".encode() * 1000})


def test_concurrent_writers_repairing_one_key_leave_one_complete_entry(tmp_path):
    broken = _entry(tmp_path)
    os.makedirs(broken)
    with open(os.path.join(broken, "a.bin"), "wb") as fh:
        fh.write(b"half")  # a killed writer's leftovers: no manifest
    ctx = multiprocessing.get_context("fork")
    barrier = ctx.Barrier(4)
    procs = [ctx.Process(target=_concurrent_put, args=(str(tmp_path), i, barrier)) for i in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(30)
    assert [p.exitcode for p in procs] == [0] * 4
    files, _ = Store(str(tmp_path)).get(KEY)
    assert files["a.bin"] in {f"writer {i}".encode() * 1000 for i in range(4)}
    assert _tmp_leftovers(tmp_path) == []


def test_disk_full_half_way_leaves_nothing_and_names_the_store(tmp_path, monkeypatch):
    import arlo_dag.engine.store_files as cache

    store = Store(str(tmp_path))
    real = cache.write_synced
    calls = []

    def full_disk(path, data):
        calls.append(path)
        if len(calls) == 2:  # the second file: write half of it, then the disk is full
            with open(path, "wb") as fh:
                fh.write(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, data)

    monkeypatch.setattr(cache, "write_synced", full_disk)
    with pytest.raises(CacheError, match=str(tmp_path)) as info:
        store.put(KEY, {"a.bin": b"x" * 1000, "b.bin": b"y" * 1000})
    assert isinstance(info.value.__cause__, OSError) and info.value.__cause__.errno == errno.ENOSPC
    assert _tmp_leftovers(tmp_path) == [] and not os.path.exists(_entry(tmp_path))
    monkeypatch.setattr(cache, "write_synced", real)
    store.put(KEY, {"a.bin": b"x"})
    assert store.get(KEY)[0] == {"a.bin": b"x"}


# Imports arlo_dag's store modules alone (not the whole package, with torch): starts in a blink.
LIGHT_IMPORT = textwrap.dedent(f"""
    import sys, types
    _pkg = types.ModuleType("arlo_dag")
    _pkg.__path__ = [{os.path.dirname(cache_module.__file__)!r}]
    sys.modules["arlo_dag"] = _pkg
    import arlo_dag.engine.store_files as cache
    from arlo_dag.engine.cache import Store
""")

_KILLED_WRITER = LIGHT_IMPORT + textwrap.dedent("""
    import random

    def slow_write(path, data):  # a write hook: stops half-way through the big file, flushed to disk
        with open(path, "wb") as fh:
            if len(data) > 2**20:
                fh.write(data[: len(data) // 2])
                fh.flush()
                print("HALF", path, flush=True)
                sys.stdin.readline()  # killed here, in the middle of the write
            fh.write(data)

    cache.write_synced = slow_write
    big = random.Random(0).randbytes(8 * 2**20)  # incompressible: written as it is, in one big file
    Store(sys.argv[1]).put(sys.argv[2], {"small.bin": b"s" * 10, "big.bin": big})
    print("DONE", flush=True)
""")


@pytest.mark.slow
def test_writer_killed_mid_write_leaves_a_missing_entry_and_a_rerun_writes_it(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(tmp_path), KEY], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("HALF"), line
    partial = line.split(" ", 1)[1].strip()
    assert 0 < os.path.getsize(partial) < 8 * 2**20  # a partial file exists
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    proc.stdin.close()
    proc.stdout.close()
    store = Store(str(tmp_path))
    assert store.get(KEY) is None and not store.contains(KEY) and store.entries() == []
    big = random.Random(0).randbytes(8 * 2**20)
    store.put(KEY, {"small.bin": b"s" * 10, "big.bin": big})
    assert store.get(KEY)[0]["big.bin"] == big
    store.clear()
    assert _tmp_leftovers(tmp_path) == []  # the killed writer's leftovers go with clear()


def _user_module(tmp_path, monkeypatch, name):
    """Write and import a user's module ``name`` that defines ``class Thing``; returns (module, its folder)."""
    mod = tmp_path / "mods" / f"{name}.py"
    mod.parent.mkdir()
    mod.write_text("class Thing:\n    pass\n")
    monkeypatch.syspath_prepend(str(mod.parent))
    return importlib.import_module(name), mod.parent


def test_entry_whose_module_is_missing_raises_and_is_kept(tmp_path, monkeypatch):
    my_user_module_xyz, mod_folder = _user_module(tmp_path, monkeypatch, "my_user_module_xyz")
    store = Store(str(tmp_path / "cache"))
    save_output(store, KEY, BlockOutput(obj_name="out", extras={"thing": my_user_module_xyz.Thing()}), meta={"stage": "s"})
    assert isinstance(load_output(store, KEY)[0].extras["thing"], my_user_module_xyz.Thing)
    monkeypatch.delitem(sys.modules, "my_user_module_xyz")
    sys.path.remove(str(mod_folder))  # as on a Dask worker that lacks the user's module
    with pytest.raises(CacheEntryUnreadableError, match="my_user_module_xyz") as info:
        load_output(store, KEY)
    assert KEY in str(info.value) and isinstance(info.value, CacheError)
    assert store.contains(KEY) and store.get(KEY) is not None  # kept


def test_entry_whose_class_is_missing_raises_and_is_kept(tmp_path, monkeypatch):
    my_user_module_abc, _ = _user_module(tmp_path, monkeypatch, "my_user_module_abc")
    store = Store(str(tmp_path / "cache"))
    save_output(store, KEY, BlockOutput(obj_name="out", extras={"thing": my_user_module_abc.Thing()}), meta={})
    monkeypatch.delattr(my_user_module_abc, "Thing")  # the module exists here, in a version without it
    with pytest.raises(CacheEntryUnreadableError, match="Thing"):
        load_output(store, KEY)
    assert store.get(KEY) is not None


def test_checksum_mismatch_still_drops_the_entry(tmp_path):
    store = Store(str(tmp_path))
    save_output(store, KEY, BlockOutput(obj_name="out", extras={"a": 1}), meta={})
    with open(os.path.join(_entry(tmp_path), "artefacts.pkl"), "r+b") as fh:
        fh.seek(3)
        fh.write(b"\x00")
    assert load_output(store, KEY) is None and not os.path.exists(_entry(tmp_path))


def test_check_writable_names_the_root_and_is_memoised(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    bad = Store(str(blocker / "cache"))
    with pytest.raises(CacheError, match="a_file"):
        bad.check_writable()
    good = Store(str(tmp_path / "cache"))
    good.check_writable()
    assert _tmp_leftovers(tmp_path / "cache") == []  # the probe was removed
    os.rmdir(tmp_path / "cache" / "tmp")
    good.check_writable()  # memoised: no second probe
    assert not os.path.exists(tmp_path / "cache" / "tmp")


def test_read_only_store_fails_before_the_first_stage_runs(tmp_path, monkeypatch, small_pipeline, car_on_hill):
    from arlo_dag.engine.executor import SerialExecutor

    ran = []
    monkeypatch.setattr(SerialExecutor, "run", lambda self, *a, **k: ran.append(1))
    blocker = tmp_path / "read_only"
    blocker.write_text("")
    with pytest.raises(CacheError, match="read_only"):
        small_pipeline().learn(env=car_on_hill, store=str(blocker / "cache"), progress=False)
    assert ran == []


def test_store_with_storage_options_pickles(tmp_path):
    store = Store(str(tmp_path), storage_options={"auto_mkdir": True})
    store.put(KEY, {"a.bin": b"abc"})
    copy = pickle.loads(pickle.dumps(store))
    assert copy.storage_options == {"auto_mkdir": True} and copy.get(KEY)[0] == {"a.bin": b"abc"}
    assert Store(copy).storage_options == {"auto_mkdir": True}
    with pytest.raises(CacheError, match="storage_options"):
        Store(str(tmp_path), storage_options=["x"])


def test_last_use_is_recorded_outside_the_entry_and_keeps_it_signed(tmp_path):
    key = "ef" + "0" * 62
    store = Store(str(tmp_path / "c"), secret="s3cret")
    store.put(key, {"a": b"payload"}, meta={"stage": "S(s)", "pipeline": "p"})
    entry = store._entry_dir(key)
    before = sorted(os.listdir(entry))
    assert store.get(key) is not None
    assert sorted(os.listdir(entry)) == before  # the marker lives under used/, not in the entry
    assert os.path.exists(store._used_marker(key))
    assert store.get(key) is not None  # still verifies with the secret
    store.delete(key)
    assert not os.path.exists(store._used_marker(key))


def test_a_read_only_used_folder_does_not_fail_a_read(tmp_path, monkeypatch):
    key = "ef" + "1" * 62
    store = Store(str(tmp_path / "c"))
    store.put(key, {"a": b"x"})

    def refuse(*args, **kwargs):
        raise PermissionError("read-only")

    monkeypatch.setattr(os, "utime", refuse)
    monkeypatch.setattr(os, "makedirs", refuse)
    assert store.get(key) is not None
