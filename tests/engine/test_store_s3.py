"""The store on a real S3 endpoint (moto_server, through s3fs): an object store without rename, where
the manifest written last is the commit marker."""

import errno
import importlib.util
import os
import pickle
import random
import signal
import socket
import subprocess
import sys
import textwrap
import time
import uuid

import pytest

from arlo_dag.core.errors import CacheError
from arlo_dag.engine.cache import Store
from tests.engine.test_store_local import LIGHT_IMPORT

KEY = "5e" * 32
BLOCK = 5 * 2**20  # S3's smallest multipart part: big files are uploaded in parts

pytestmark = [pytest.mark.s3,
              pytest.mark.skipif(importlib.util.find_spec("moto") is None or importlib.util.find_spec("s3fs") is None,
                                 reason="needs the test extra: moto[server] and s3fs")]


def _free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def s3_endpoint():
    port = _free_port()
    env = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1"}
    proc = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, **env})
    deadline = time.time() + 30
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            if time.time() > deadline or proc.poll() is not None:
                proc.kill()
                pytest.fail("moto_server did not start")
            time.sleep(0.05)
    with pytest.MonkeyPatch.context() as mp:
        for k, v in env.items():
            mp.setenv(k, v)
        yield f"http://127.0.0.1:{port}"
    proc.kill()
    proc.wait(10)


@pytest.fixture
def s3(s3_endpoint):
    """``(root, storage_options, fs)`` of a fresh bucket."""
    import s3fs

    opts = {"endpoint_url": s3_endpoint, "default_block_size": BLOCK}
    bucket = f"arlo-{uuid.uuid4().hex[:12]}"
    fs = s3fs.S3FileSystem(**opts)
    fs.mkdir(bucket)
    return f"s3://{bucket}/cache", opts, fs


def _entry(root, key=KEY):
    return f"{root[len('s3://'):]}/entries/{key[:2]}/{key}"


@pytest.mark.slow
def test_round_trip_listing_and_pickling(s3):
    root, opts, fs = s3
    store = Store(root, storage_options=opts)
    store.check_writable()
    store.put(KEY, {"a.bin": b"abc", "b.bin": b"x" * 1000}, meta={"stage": "t"})
    files, manifest = store.get(KEY)
    assert files == {"a.bin": b"abc", "b.bin": b"x" * 1000} and manifest["meta"]["stage"] == "t"
    copy = pickle.loads(pickle.dumps(store))  # as sent to a Dask worker
    assert copy.get(KEY)[0] == files
    assert [e.key for e in copy.entries()] == [KEY] and copy.size() == 1003
    store.clear()
    assert store.entries() == [] and store.get(KEY) is None


@pytest.mark.parametrize("before, damaged, new", [
    (None, {"artefacts.pkl": b"half written"}, {"artefacts.pkl": b"complete"}),  # files without a manifest
    ({"a.bin": b"old"}, {"manifest.json": b'{"key": "trunc'}, {"a.bin": b"new"}),  # a damaged manifest
], ids=["files without a manifest", "damaged manifest"])
def test_an_entry_without_a_sound_manifest_is_not_one_and_a_write_commits_it(s3, before, damaged, new):
    root, opts, fs = s3
    store = Store(root, storage_options=opts)
    if before is not None:
        store.put(KEY, before)
    ((name, content),) = damaged.items()
    fs.pipe_file(f"{_entry(root)}/{name}", content)
    assert store.get(KEY) is None and not store.contains(KEY) and store.entries() == []
    store.put(KEY, new)
    assert store.get(KEY)[0] == new


def test_checksum_mismatch_drops_the_entry(s3):
    root, opts, fs = s3
    store = Store(root, storage_options=opts)
    store.put(KEY, {"a.bin": b"12345"})
    obj = store.get(KEY)[1]["files"]["a.bin"]["object"]
    fs.pipe_file(f"{_entry(root)}/{obj}", b"54321")
    assert store.get(KEY) is None and not fs.exists(f"{_entry(root)}/manifest.json")


@pytest.mark.slow
def test_failed_write_removes_its_objects_and_names_the_store(s3, monkeypatch):
    import arlo_dag.engine.store_files as cache

    root, opts, fs = s3
    store = Store(root, storage_options=opts)
    real, calls = cache.write_object, []

    def full(fs_, path, data):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(fs_, path, data)

    monkeypatch.setattr(cache, "write_object", full)
    with pytest.raises(CacheError, match=root):
        store.put(KEY, {"a.bin": b"a", "b.bin": b"b"})
    fs.invalidate_cache()
    assert fs.find(_entry(root)) == []  # the first file was removed again, no manifest was written


def test_missing_bucket_is_found_by_check_writable(s3):
    root, opts, fs = s3
    with pytest.raises(CacheError, match="no-such-bucket"):
        Store(f"s3://no-such-bucket-{uuid.uuid4().hex[:8]}/cache", storage_options=opts).check_writable()


_KILLED_WRITER = LIGHT_IMPORT + textwrap.dedent("""
    import json
    import random

    def slow_write(fs, path, data):  # a write hook: uploads part of the big file, then is killed
        with fs.open(path, "wb") as fh:
            if len(data) > 2**20:
                fh.write(data[: len(data) // 2])
                fh.flush()  # more than one block buffered: the first part is uploaded
                print("HALF", path, flush=True)
                sys.stdin.readline()  # killed here, in the middle of the write
            fh.write(data)

    cache.write_object = slow_write
    store = Store(sys.argv[1], storage_options=json.loads(sys.argv[2]))
    big = random.Random(0).randbytes(12 * 2**20)  # incompressible: uploaded as it is, in parts
    store.put(sys.argv[3], {"small.bin": b"s" * 10, "big.bin": big})
    print("DONE", flush=True)
""")


@pytest.mark.slow
def test_worker_killed_mid_write_leaves_a_missing_entry_and_a_rerun_writes_it(s3):
    import json

    root, opts, fs = s3
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, root, json.dumps(opts), KEY],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("HALF"), line
    big = line.split(" ", 1)[1].strip()
    bucket, obj = big.split("/", 1)
    uploads = fs.call_s3("list_multipart_uploads", Bucket=bucket).get("Uploads", [])
    partial = [u for u in uploads if u["Key"] == obj]
    assert partial, uploads  # the big object is being written: one part is uploaded
    parts = fs.call_s3("list_parts", Bucket=bucket, Key=obj, UploadId=partial[0]["UploadId"])["Parts"]
    assert len(parts) >= 1
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    proc.stdin.close()
    proc.stdout.close()
    fs.invalidate_cache()
    left = [p.rsplit("/", 1)[1] for p in fs.find(_entry(root))]
    assert len(left) == 1 and left[0].startswith("small.bin.")  # the small file was written, no manifest
    store = Store(root, storage_options=opts)
    assert store.get(KEY) is None and not store.contains(KEY) and store.entries() == []
    big = random.Random(0).randbytes(12 * 2**20)
    store.put(KEY, {"small.bin": b"s" * 10, "big.bin": big})
    files, _ = Store(root, storage_options=opts).get(KEY)
    assert files["big.bin"] == big and files["small.bin"] == b"s" * 10


@pytest.mark.slow
def test_compression_and_eviction_on_s3(s3):
    from arlo_dag.engine import cache_admin, store_cap

    root, opts, fs = s3
    store = Store(root, storage_options=opts)
    store.eviction_grace = 0
    big = b"0123456789abcdef" * (2**20 // 16) * 2
    for i, (pipeline, point) in enumerate([("keep", None), ("p", None), ("p", None), ("p", "f" * 64), ("p", "f" * 64)]):
        meta = {"stage": "ModelGenerationX(x)", "pipeline": pipeline, "refs": {}}
        if point:
            meta["continuation"] = {"family": point, "budget": "n", "value": i}
        store.put(f"{i:02x}" * 32, {"artefacts.pkl": big}, meta=meta)
    manifest = store.get("00" * 32)[1]
    assert manifest["files"]["artefacts.pkl"]["codec"] == "zstd" and store.get("00" * 32)[0]["artefacts.pkl"] == big
    assert cache_admin.pin(store, "keep") == ("pipelines", "keep")
    inv = store_cap.scan(store)
    assert inv.by_kind()["points"][0] == 2 and inv.by_kind()["models"][0] == 3
    one = inv.entries[0].size
    removed = store_cap.evict(store, inv, target=inv.total - 3 * one, now=time.time() + 100)
    assert [e.kind for e in removed] == ["points", "points", "models"]  # budget points first
    left = {e.key for e in store.entries()}
    assert "00" * 32 in left and len(left) == 2
    for e in removed:  # the manifest went first: a reader sees the entry missing
        assert store.get(e.key) is None and not fs.exists(f"{store._entry_dir(e.key)}/manifest.json")
    assert {e.key for e in store_cap.evict(store, store_cap.scan(store), target=0, now=time.time() + 100)} \
        == left - {"00" * 32}  # the pinned pipeline's entry stays


@pytest.mark.slow
def test_a_reader_losing_the_race_with_eviction_on_s3_reads_a_miss(s3):
    from arlo_dag.engine import store_cap

    root, opts, fs = s3
    store = Store(root, storage_options=opts)
    store.put(KEY, {"a.bin": b"x" * 1000})

    class EvictedMidRead(Store):
        def _read_files(self, key, manifest, decode=True):
            other = Store(root, storage_options=opts)
            other.eviction_grace = 0
            assert [e.key for e in store_cap.evict(other, store_cap.scan(other), target=0)] == [KEY]
            return super()._read_files(key, manifest, decode)

    assert EvictedMidRead(root, storage_options=opts).get(KEY) is None
    store.put(KEY, {"a.bin": b"x" * 1000})
    assert store.get(KEY)[0] == {"a.bin": b"x" * 1000}
