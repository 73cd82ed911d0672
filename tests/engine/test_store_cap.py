"""The size cap: where it comes from, what is evicted first, what never is (pins, leases, fresh entries,
an entry being read), eviction during a run, two processes and a Dask cluster writing one capped store,
and a full disk that never fails a run (simulated at the write layer, and on a real 30 MB tmpfs when this
machine lets the tests mount one)."""

import errno
import json
import multiprocessing
import os
import random
import shutil
import subprocess
import time
import uuid

import numpy as np
import pytest

import arlo_dag.engine.store_files as store_files
from arlo_dag import BlockOutput, CacheError, Capabilities, Categorical, Integer, Metric, ModelGeneration, Store, stage
from arlo_dag.app.cli import main
from arlo_dag.engine import lease, store_cap, store_policy
from arlo_dag.engine.cache_admin import parse_size
from arlo_dag.engine.store_signing import sign_manifest
from arlo_dag.engine.writer import EntriesNotStoredWarning, PendingWrites, not_stored
from arlo_dag.identity import MemoDict


def _key(i):
    return f"{i:02x}" * 32


def _put(store, i, size=50_000, stage="ModelGenerationX(fqi)", pipeline="p", point=None, refs=None, parquet=False):
    meta = {"stage": stage, "pipeline": pipeline, "refs": refs or {}}
    if point is not None:
        meta["continuation"] = {"family": point, "budget": "n_iterations", "value": i}
    name = "train_data.parquet" if parquet else "artefacts.pkl"
    store.put(_key(i), {name: random.Random(i).randbytes(size)}, meta=meta)  # incompressible: stored as is
    return _key(i)


def _age(store, key, seconds_ago):
    """Make ``key`` look written and last used ``seconds_ago`` (its manifest, signed again, and its marker)."""
    when = time.time() - seconds_ago
    path = os.path.join(store._entry_dir(key), "manifest.json")
    with open(path) as fh:
        manifest = json.load(fh)
    manifest["created"] = when
    manifest.pop("hmac", None)
    with open(path, "w") as fh:
        json.dump(sign_manifest(manifest, store._secret), fh)
    marker = store._used_marker(key)
    os.makedirs(os.path.dirname(marker), exist_ok=True)
    open(marker, "ab").close()
    os.utime(marker, (when, when))


def _keys(store):
    return {e.key for e in store.entries()}


@pytest.mark.parametrize("text, size", [("5GiB", 5 * 2**30), ("5G", 5 * 10**9), ("100MiB", 100 * 2**20),
                                        ("500M", 500 * 10**6), ("1.5k", 1500), ("64KiB", 65536), ("123", 123),
                                        ("2gb", 2 * 10**9), (1000, 1000), ("0", None), ("none", None), (0, None)])
def test_sizes_as_ccache_writes_them(text, size):
    assert parse_size(text) == size


def test_a_bad_size_is_refused_naming_it():
    with pytest.raises(CacheError, match="'5 parsecs' is not a size"):
        parse_size("5 parsecs", "--cache-max-size")


def test_the_cap_comes_from_the_argument_then_the_environment_then_the_config_file_then_the_default(tmp_path,
                                                                                                   monkeypatch):
    monkeypatch.delenv(store_cap.MAX_SIZE_ENV, raising=False)
    root = tmp_path / "c"
    assert Store(str(root)).max_size == 5 * 2**30
    root.mkdir()
    (root / "config.toml").write_text('# the store\'s settings\nmax_size = "100MiB"\n')
    assert Store(str(root)).max_size == 100 * 2**20
    monkeypatch.setenv(store_cap.MAX_SIZE_ENV, "2G")
    assert Store(str(root)).max_size == 2 * 10**9
    assert Store(str(root), max_size="1MiB").max_size == 2**20 and Store(str(root), max_size=0).max_size is None
    monkeypatch.setenv(store_cap.MAX_SIZE_ENV, "lots")
    with pytest.raises(CacheError, match="ARLO_DAG_CACHE_MAX_SIZE"):
        Store(str(root)).check_writable()  # before the first stage runs
    monkeypatch.delenv(store_cap.MAX_SIZE_ENV)
    (root / "config.toml").write_text("max_size = [unclosed\n")
    with pytest.raises(CacheError, match="config.toml"):
        Store(str(root)).check_writable()


def test_budget_points_go_first_then_results_each_least_recently_used_first(tmp_path):
    store = Store(str(tmp_path / "c"))
    old_result, new_result = _put(store, 1), _put(store, 2)
    old_point, new_point = _put(store, 3, point="f" * 64), _put(store, 4, point="f" * 64)
    for key, ago in ((old_result, 400), (new_result, 300), (old_point, 200), (new_point, 100)):
        _age(store, key, ago)
    os.makedirs(store.aux_path("points", "ff", "f" * 64), exist_ok=True)
    open(store.aux_path("points", "ff", "f" * 64, "3"), "wb").close()
    inv = store_cap.scan(store)
    assert inv.total == 200_000 + inv.aux["plan records"] + inv.aux["observed index"]
    removed = store_cap.evict(store, inv, target=60_000)
    assert [e.key for e in removed] == [old_point, new_point, old_result]
    assert _keys(store) == {new_result}
    assert not os.path.exists(store.aux_path("points", "ff", "f" * 64, "3"))  # the point's index went too


def test_entries_written_or_read_in_the_grace_period_or_leased_are_kept(tmp_path):
    store = Store(str(tmp_path / "c"))
    fresh, leased, old = _put(store, 1), _put(store, 2), _put(store, 3)
    for key in (leased, old):
        _age(store, key, 100)
    held = lease.acquire(store, leased)
    try:
        removed = store_cap.evict(store, store_cap.scan(store), target=0)
        assert [e.key for e in removed] == [old] and _keys(store) == {fresh, leased}
    finally:
        held.release()
    _age(store, fresh, 100)
    assert store.get(fresh) is not None  # a read just now: its marker is fresh again
    removed = store_cap.evict(store, store_cap.scan(store), target=0)
    assert [e.key for e in removed] == [leased] and _keys(store) == {fresh}


def test_a_dataset_holder_goes_with_the_entries_that_refer_to_it_and_a_pinned_referrer_keeps_it(tmp_path):
    store = Store(str(tmp_path / "c"))
    holder = _put(store, 1, stage="DataGenerationX(gen)", parquet=True)
    referrer = _put(store, 2, size=1000, stage="FeatureEngineeringIdentity(fe)", refs={"train_data": holder})
    other = _put(store, 3)
    for key, ago in ((holder, 300), (referrer, 200), (other, 100)):
        _age(store, key, ago)
    assert {e.key: e.kind for e in store.entries()} == {holder: "datasets", referrer: "datasets", other: "models"}
    assert main(["cache", "pin", referrer[:12], "--cache-dir", store.root]) == 0
    removed = store_cap.evict(store, store_cap.scan(store), target=0)
    assert [e.key for e in removed] == [other]  # the pinned referrer needs its holder
    assert main(["cache", "unpin", referrer[:12], "--cache-dir", store.root]) == 0
    removed = store_cap.evict(store, store_cap.scan(store), target=40_000)  # the holder alone would do
    assert {e.key for e in removed} == {holder, referrer} and _keys(store) == set()


def test_a_pinned_pipeline_survives_gc_max_size_and_dry_run_removes_nothing(tmp_path, capsys):
    store = Store(str(tmp_path / "c"))
    kept = [_put(store, i, pipeline="keep_me") for i in (1, 2)] + [_put(store, 3, pipeline="keep_me", point="e" * 64)]
    others = [_put(store, i, pipeline="scratch") for i in (4, 5)]
    for n, key in enumerate(kept + others):
        _age(store, key, 500 - n)
    assert main(["cache", "pin", "keep_me", "--cache-dir", store.root]) == 0
    assert main(["cache", "pin", "--cache-dir", store.root]) == 0
    assert "pipeline  keep_me" in capsys.readouterr().out
    assert main(["cache", "gc", "--max-size", "1", "--dry-run", "--cache-dir", store.root]) == 0
    out = capsys.readouterr().out
    assert out.count("  would evict ") == 2 and "would evict 2 entries" in out and len(_keys(store)) == 5
    assert main(["cache", "gc", "--max-size", "1", "--cache-dir", store.root]) == 0
    assert _keys(store) == set(kept)  # the pinned pipeline's entries, its budget point too
    assert "the rest is pinned" in capsys.readouterr().out
    assert main(["cache", "ls", "--cache-dir", store.root]) == 0
    assert capsys.readouterr().out.count("*  ") == 3  # pinned entries are starred
    assert main(["cache", "unpin", "keep_me", "--cache-dir", store.root]) == 0
    assert main(["cache", "gc", "--max-size", "1", "--cache-dir", store.root]) == 0
    assert _keys(store) == set()
    assert main(["cache", "pin", "nothing_of_that_name", "--cache-dir", store.root]) == 2


def test_after_write_evicts_down_to_the_low_water_mark_once_past_the_cap(tmp_path):
    store = Store(str(tmp_path / "c"), max_size=250_000)
    store.eviction_grace = 0
    writes = PendingWrites(background=False)
    for i in range(8):
        writes.put(store, _key(i), {"a.bin": random.Random(i).randbytes(50_000)}, {"stage": f"S(s{i})"})
        time.sleep(0.02)  # distinct last-use times
        assert store_cap.scan(store).total <= 250_000 + 50_000  # never more than one entry past the cap
    assert _keys(store) == {_key(i) for i in (4, 5, 6, 7)}  # the oldest went: 4 entries fit under 90 %


# -- a block whose output has a chosen size ---------------------------------------------------------------------
@stage(version="1")
def sized_stage(params, data, env, seed):
    """An output of ``size`` incompressible bytes (its name's bytes: one per block)."""
    payload = np.frombuffer(random.Random(params["block_obj_name"]).randbytes(int(params["size"])), np.uint8)
    return BlockOutput(obj_name=params["block_obj_name"], env=env, extras={"payload": payload})


class SizedBlock(ModelGeneration):
    capabilities = Capabilities()
    stage_function = staticmethod(sized_stage)

    def default_algo_params(self):
        return {"size": Integer(hp_name="size", current_actual_value=1000, range_of_values=[1, 10**9], obj_name="s"),
                "tag": Categorical(hp_name="tag", current_actual_value="", obj_name="tag")}


class Constant(Metric):
    def evaluate(self, block_res, block=None, train_data=None, env=None):
        self.eval_mean, self.eval_var = 1.0, 0.0
        return 1.0


def sized(name, size):
    b = SizedBlock(eval_metric=Constant(obj_name="const", verbosity=0), obj_name=name, verbosity=0)
    params = b.get_params()
    params["size"] = params["size"].with_value(int(size))
    b.set_params(params)
    return b


@pytest.fixture
def env():
    from stages import BaseCarOnHill

    return BaseCarOnHill(obj_name="c", verbosity=0)


@pytest.fixture
def always_store(monkeypatch):
    monkeypatch.setattr(store_policy.DEFAULT_POLICY, "enabled", False)  # never skipped as cheap to recompute


SEEN = MemoDict()  # what the evictions saw (a memo: never part of a cache key)
_REAL_EVICT = store_cap.evict


def _noting_evict(store, inv, target, **kw):
    SEEN.setdefault("at_evictions", []).append({e.key for e in inv.entries})
    return _REAL_EVICT(store, inv, target, **kw)


@pytest.mark.slow
def test_eviction_during_a_run_keeps_the_store_under_its_cap_and_the_run_whole(tmp_path, monkeypatch, small_pipeline,
                                                                                car_on_hill):
    root = str(tmp_path / "c")
    first = small_pipeline(name="pipe")
    first.learn(env=car_on_hill, store=root)
    old = _keys(Store(root))
    inv = store_cap.scan(Store(root))  # the second run's plan record replaces the first's: the same pipeline
    store = Store(root, max_size=int(sum(inv.aux.values()) + 1.5 * sum(e.size for e in inv.entries)))
    store.eviction_grace = 0
    SEEN.clear()
    monkeypatch.setattr(store_cap, "evict", _noting_evict)  # kept for the rerun too: engine code is in its keys
    second = small_pipeline(n_samples=200, name="pipe")  # other keys, about as many bytes
    out = second.learn(env=car_on_hill, store=store)
    assert [r.status for r in second.last_run.records] == ["miss"] * 5 and np.isfinite(out.policy_eval["eval_mean"])
    new = {r.key for r in second.last_run.records}
    assert SEEN["at_evictions"] and not new <= SEEN["at_evictions"][0]  # evicted while the run still wrote
    inv = store_cap.scan(store)
    assert old - _keys(store) and new <= _keys(store)  # the first run's entries went, least recently used first
    assert inv.total <= store.max_size
    again = small_pipeline(n_samples=200, name="pipe")
    again.learn(env=car_on_hill, store=store)
    assert [r.status for r in again.last_run.records] == ["hit"] * 5


# -- an entry read while it is evicted ------------------------------------------------------------------------
def test_a_reader_that_loses_the_race_with_eviction_reads_a_miss_never_a_partial_entry(tmp_path):
    store = Store(str(tmp_path / "c"))
    key = _put(store, 1)
    _age(store, key, 100)

    class EvictedMidRead(Store):  # the worst moment: manifest read and marker touched, files not yet read
        def _read_files(self, key_, manifest, decode=True):
            other = Store(self.root)  # another process's view of the store
            other.eviction_grace = 0
            assert [e.key for e in store_cap.evict(other, store_cap.scan(other), target=0)] == [key]
            return super()._read_files(key_, manifest, decode)

    assert EvictedMidRead(store.root).get(key) is None and _keys(store) == set()
    _put(store, 1)  # a later write stores it again: the reader's miss removed nothing
    assert store.get(key)[0]["artefacts.pkl"] == random.Random(1).randbytes(50_000)


def test_an_entry_being_read_is_not_evicted(tmp_path):
    store = Store(str(tmp_path / "c"))
    key, other = _put(store, 1), _put(store, 2)
    _age(store, key, 100)
    _age(store, other, 100)
    seen = []

    class SlowReader(Store):  # another process evicts while this one reads
        def _read_files(self, key_, manifest, decode=True):
            seen.extend(e.key for e in store_cap.evict(store, store_cap.scan(store), target=0))
            return super()._read_files(key_, manifest, decode)

    files, _ = SlowReader(store.root).get(key)
    assert files["artefacts.pkl"] == random.Random(1).randbytes(50_000)
    assert seen == [other] and _keys(store) == {key}


def _read_loop(root, key, expected, n, out):
    store = Store(root)
    seen = []
    for _ in range(n):
        try:
            got = store.get(key)
        except Exception as exc:  # noqa: BLE001 - what the test must never see
            seen.append(f"raised {type(exc).__name__}: {exc}")
            continue
        seen.append("miss" if got is None else "whole" if got[0]["artefacts.pkl"] == expected else "WRONG")
    out.put(seen)


def test_concurrent_readers_of_an_entry_evicted_and_rewritten_see_it_whole_or_missing(tmp_path):
    store = Store(str(tmp_path / "c"))
    store.eviction_grace = 0
    key = _put(store, 1, size=400_000)
    expected = random.Random(1).randbytes(400_000)
    ctx = multiprocessing.get_context("fork")
    out = ctx.Queue()
    readers = [ctx.Process(target=_read_loop, args=(store.root, key, expected, 300, out)) for _ in range(2)]
    for p in readers:
        p.start()
    evicted = 0
    while any(p.is_alive() for p in readers) and evicted < 200:
        evicted += len(store_cap.evict(store, store_cap.scan(store), target=0))
        _put(store, 1, size=400_000)
    seen = [x for _ in readers for x in out.get(timeout=120)]
    for p in readers:
        p.join(30)
    assert evicted > 0 and set(seen) <= {"whole", "miss"}, sorted(set(seen))
    assert store.get(key)[0]["artefacts.pkl"] == expected
    assert not [n for n in os.listdir(os.path.join(store.root, "tmp")) if not n.startswith("probe")]


# -- two processes, and a Dask cluster, writing one capped store ---------------------------------------------
def _writer(root, offset, n, errors):
    try:
        store = Store(root, max_size=600_000)
        store.eviction_grace = 0
        writes = PendingWrites(background=False)
        for i in range(offset, offset + n):
            writes.put(store, _key(i), {"a.bin": random.Random(i).randbytes(60_000)}, {"stage": f"S(s{i})"})
    except BaseException as exc:  # noqa: BLE001
        errors.put(repr(exc))


@pytest.mark.slow
def test_two_processes_writing_one_capped_store(tmp_path):
    root = str(tmp_path / "c")
    ctx = multiprocessing.get_context("fork")
    errors = ctx.Queue()
    procs = [ctx.Process(target=_writer, args=(root, offset, 25, errors)) for offset in (0, 100)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0] and errors.empty()
    store = Store(root, max_size=600_000)
    store.eviction_grace = 0
    store_cap.enforce(store, final=True)
    inv = store_cap.scan(store)
    assert 0 < len(inv.entries) and inv.total <= 600_000
    for e in inv.entries:  # every entry left is whole
        assert store.get(e.key)[0]["a.bin"] == random.Random(int(e.key[:2], 16)).randbytes(60_000)


@pytest.mark.slow
@pytest.mark.dask
@pytest.mark.timeout(600)
def test_a_dask_cluster_of_two_workers_under_a_cap(tmp_path, env, always_store):
    from arlo_dag import DaskExecutor
    from arlo_dag.tuners.trials import TrialPool, run_trial

    store = Store(str(tmp_path / "c"), max_size=1_500_000)
    store.eviction_grace = 0
    with DaskExecutor(n_workers=2) as ex:
        pool = TrialPool(ex)
        inputs = pool.share([(None, env.to_spec())])
        for n in range(6):  # 2.4 MB of outputs
            pool.submit(n, run_trial, n, sized(f"b{n}", 400_000), inputs, [n], Constant(obj_name="c"), store)
        results = dict(pool.next_done() for _ in range(6))
    assert all(r.status == "complete" for r in results.values()), [r.error for r in results.values()]
    assert len({r.worker for r in results.values()}) == 2
    store_cap.enforce(store, final=True)
    inv = store_cap.scan(store)
    assert inv.total <= store.max_size and inv.entries


# -- a full disk ------------------------------------------------------------------------------------------------
class _SmallDisk:
    """``store_files.write_synced`` / ``write_plain`` that fail with ENOSPC (after writing what fits) once the files
    under ``root`` would pass ``capacity`` bytes: a small filesystem, simulated at the write layer."""

    def __init__(self, root, capacity, monkeypatch):
        self.root, self.capacity = root, capacity
        for name in ("write_synced", "write_plain"):
            monkeypatch.setattr(store_files, name, self._write(getattr(store_files, name)))

    def used(self):
        return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(self.root) for f in fs
                   if os.path.exists(os.path.join(d, f)))

    def _write(self, real):
        def write(path, data):
            room = self.capacity - self.used()
            if len(data) > room:
                with open(path, "wb") as fh:
                    fh.write(data[:max(room, 0)])
                raise OSError(errno.ENOSPC, "No space left on device")
            real(path, data)
        return write


def _runs(env, store, names, size):
    outs = []
    for name in names:
        b = sized(name, size)
        outs.append(b.learn(env=env, store=store))
    return outs


@pytest.mark.slow
def test_a_full_disk_never_fails_a_run_and_leaves_nothing_half_written(tmp_path, env, always_store, monkeypatch):
    root = str(tmp_path / "c")
    disk = _SmallDisk(root, 3_000_000, monkeypatch)
    store = Store(root, max_size=0)  # no cap: nothing may be evicted
    before = len(not_stored())
    with pytest.warns(EntriesNotStoredWarning, match=r"not stored: SizedBlock\(b[2-5]\)"):
        outs = _runs(env, store, [f"b{i}" for i in range(6)], 1_000_000)  # 6 MB on a 3 MB disk
    assert [len(o.extras["payload"]) for o in outs] == [1_000_000] * 6  # every run returned its result
    missing = {k for k, _, _ in not_stored()[before:]}
    assert missing and not missing & _keys(store) and disk.used() <= 3_000_000
    assert not os.listdir(os.path.join(root, "tmp"))  # nothing half-written stays
    with pytest.warns(EntriesNotStoredWarning):
        again = _runs(env, store, [f"b{i}" for i in range(6)], 1_000_000)  # and again: still no error
    assert [len(o.extras["payload"]) for o in again] == [1_000_000] * 6


@pytest.mark.slow
def test_a_full_disk_with_a_cap_set_makes_room_by_eviction_first(tmp_path, env, always_store, monkeypatch):
    root = str(tmp_path / "c")
    disk = _SmallDisk(root, 3_000_000, monkeypatch)
    store = Store(root)  # the default cap, far above this disk
    store.eviction_grace = 0
    _runs(env, store, [f"b{i}" for i in range(6)], 1_000_000)
    last = sized("b5", 1_000_000)
    last.learn(env=env, store=store)
    assert [r.status for r in last.last_run.records] == ["hit", "hit"]  # the newest made room for itself
    assert disk.used() <= 3_000_000 and not os.listdir(os.path.join(root, "tmp"))
    assert sized("b0", 1_000_000).learn(env=env, store=store) is not None  # the oldest went: recomputed


@pytest.fixture
def tmpfs_30mb(tmp_path):
    """A real 30 MB tmpfs (root and mount rights needed: skipped otherwise)."""
    mount = tmp_path / "small_disk"
    mount.mkdir()
    if not hasattr(os, "geteuid") or os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=30m", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield str(mount)
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


@pytest.mark.slow
def test_a_run_needing_62_mb_on_a_real_30_mb_filesystem(tmpfs_30mb, env, always_store):
    names = [f"t{uuid.uuid4().hex[:6]}_{i}" for i in range(31)]  # 31 x 2 MB, incompressible
    store = Store(os.path.join(tmpfs_30mb, "cache"), max_size=0)
    before = len(not_stored())
    with pytest.warns(EntriesNotStoredWarning):
        outs = _runs(env, store, names, 2_000_000)
    assert len(outs) == 31 and all(len(o.extras["payload"]) == 2_000_000 for o in outs)
    assert len(not_stored()) > before
    assert not os.listdir(os.path.join(tmpfs_30mb, "cache", "tmp"))
    with pytest.warns(EntriesNotStoredWarning):  # and again, once the space is freed by hand
        store.clear()
        _runs(env, store, names, 2_000_000)
    capped = Store(os.path.join(tmpfs_30mb, "cache"))  # with the default cap: eviction makes room
    capped.eviction_grace = 0
    capped.clear()
    _runs(env, capped, names, 2_000_000)
    newest = sized(names[-1], 2_000_000)
    newest.learn(env=env, store=capped)
    assert [r.status for r in newest.last_run.records] == ["hit", "hit"]
    assert not os.listdir(os.path.join(tmpfs_30mb, "cache", "tmp"))
