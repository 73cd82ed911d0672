"""Engine performance behaviours: background writes, the store policy, leases, shared work
across concurrent trials on a real LocalCluster."""

import os
import threading
import time

import numpy as np
import pytest

from arlo_dag import (
    BlockOutput,
    CacheError,
    Capabilities,
    Categorical,
    DaskExecutor,
    Metric,
    ModelGeneration,
    Real,
    Store,
    stage,
)
from arlo_dag.engine import lease, store_policy
from arlo_dag.engine.outputs_io import save_output
from arlo_dag.engine.store_policy import StorePolicy
from arlo_dag.engine.writer import EntriesNotStoredWarning, not_stored
from arlo_dag.identity import MemoDict
from arlo_dag.tuners.trials import TrialPool, run_trial

EVENTS = MemoDict()  # what the stages saw, per test (a memo: never part of a cache key)


@stage(version="1")
def perf_stage(params, data, env, seed):
    """Sleep ``seconds``, append a line to ``log`` (when given), return a ``payload`` of 300,000 floats."""
    EVENTS.setdefault("started", []).append(time.time())
    time.sleep(float(params["seconds"]))
    if params["log"]:
        with open(params["log"], "a") as fh:
            fh.write(f"{os.getpid()}\n")
    payload = params["payload"]
    extras = {}
    if payload == "zeros":
        extras["blob"] = np.zeros(300_000)
    elif payload == "random":
        extras["blob"] = np.random.default_rng(0).random(300_000)
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env, extras=extras)


class PerfBlock(ModelGeneration):
    capabilities = Capabilities()
    stage_function = staticmethod(perf_stage)

    def default_algo_params(self):
        return {"seconds": Real(hp_name="seconds", current_actual_value=0.0, range_of_values=[0, 60], obj_name="s"),
                "log": Categorical(hp_name="log", current_actual_value="", obj_name="log"),
                "payload": Categorical(hp_name="payload", current_actual_value="none", obj_name="payload")}


class WhenEvaluated(Metric):
    """A constant evaluation that notes when it ran."""

    def evaluate(self, block_res, block=None, train_data=None, env=None):
        EVENTS.setdefault("evaluated", []).append(time.time())
        self.eval_mean, self.eval_var = 1.0, 0.0
        return 1.0


def block(seconds=0.0, log="", payload="none", name="perf"):
    b = PerfBlock(eval_metric=WhenEvaluated(obj_name="when", verbosity=0), obj_name=name, verbosity=0)
    params = b.get_params()
    params["seconds"] = params["seconds"].with_value(float(seconds))
    params["log"] = params["log"].with_value(log)
    params["payload"] = params["payload"].with_value(payload)
    b.set_params(params)
    return b


@pytest.fixture
def env():
    from stages import BaseCarOnHill

    return BaseCarOnHill(obj_name="c", verbosity=0)


@pytest.fixture(autouse=True)
def fresh_events():
    EVENTS.clear()
    store_policy._WRITE_BPS.clear()
    yield
    EVENTS.clear()


class SlowStore(Store):
    """A store whose writes take 0.5 s each; it notes when each write ended."""

    def put(self, key, files, meta=None):
        time.sleep(0.5)
        super().put(key, files, meta)
        EVENTS.setdefault("committed", []).append(time.time())


class FailingStore(Store):
    def put(self, key, files, meta=None):
        raise CacheError(f"disk full (test) writing {key[:8]}")  # what Store.put raises for ENOSPC


@pytest.mark.slow
def test_the_next_stage_runs_while_the_entry_is_written_and_learn_waits_for_it(tmp_path, env):
    store = SlowStore(str(tmp_path / "cache"))
    b = block()
    b.learn(env=env, store=store)
    assert EVENTS["evaluated"][0] < EVENTS["committed"][0]  # evaluation started before the block's entry was in
    assert len(store.entries()) == 2  # learn() returned only once both entries were committed
    again = block()
    again.learn(env=env, store=store)
    assert [r.status for r in again.last_run.records] == ["hit", "hit"]


def test_a_failed_background_write_warns_returns_the_result_and_leaves_no_entry(tmp_path, env):
    store = FailingStore(str(tmp_path / "cache"))
    b = block()
    with pytest.warns(EntriesNotStoredWarning, match=r"2 entries .* not stored: PerfBlock\(perf\) .*disk full"):
        out = b.learn(env=env, store=store)  # the run finishes: the stage's result is returned
    assert isinstance(out, BlockOutput) and out.policy_eval["eval_mean"] == 1.0
    assert {r.key for r in b.last_run.records} <= {key for key, _, _ in not_stored()}
    assert Store(str(tmp_path / "cache")).entries() == []
    rerun = block()
    rerun.learn(env=env, store=Store(str(tmp_path / "cache")))
    assert [r.status for r in rerun.last_run.records] == ["miss", "miss"]  # a miss, never a wrong hit


def test_store_policy_stores_small_outputs_and_records_it(tmp_path, env):
    b = block()
    b.learn(env=env, store=Store(str(tmp_path / "cache")))
    assert [r.stored for r in b.last_run.records] == ["stored", "stored"]


@pytest.mark.slow
def test_store_policy_skips_an_output_dearer_to_store_than_to_recompute(tmp_path, env, monkeypatch):
    monkeypatch.setattr(store_policy.DEFAULT_POLICY, "local_write_bps", 1e6)  # 2.4 MB: over 2 s to write
    store = Store(str(tmp_path / "cache"))
    b = block(payload="random")  # incompressible, computed at once
    out = b.learn(env=env, store=store)
    record = b.last_run.records[0]
    assert record.stored.startswith("skipped: 2 MiB,") and "to store+load" in record.stored
    assert b.last_run.records[1].stored == "stored"  # the (small) evaluation is stored
    again = block(payload="random")
    again_out = again.learn(env=env, store=store)
    assert again.last_run.records[0].status == "miss"  # recomputed, not served
    assert np.array_equal(out.extras["blob"], again_out.extras["blob"])


@pytest.mark.slow
def test_store_policy_says_when_the_store_will_compress_and_the_entry_reads_back(tmp_path, env, monkeypatch):
    monkeypatch.setattr(store_policy.DEFAULT_POLICY, "local_write_bps", 5e6)
    store = Store(str(tmp_path / "cache"))
    b = block(seconds=1.0, payload="zeros")  # 2.4 MB of zeros, 1 s to compute
    b.learn(env=env, store=store)
    assert b.last_run.records[0].stored.startswith("compressed (")
    entry = [e for e in store.entries() if e.raw_size > 2_000_000]
    assert len(entry) == 1 and entry[0].size < 100_000 and entry[0].files == ["artefacts.npz", "artefacts.pkl"]
    again = block(seconds=1.0, payload="zeros")
    out = again.learn(env=env, store=store)
    assert [r.status for r in again.last_run.records] == ["hit", "hit"]
    assert np.array_equal(out.extras["blob"], np.zeros(300_000))


def test_an_entry_zlib_compressed_by_an_older_version_still_reads(tmp_path):
    import zlib

    import cloudpickle

    from arlo_dag.engine.outputs_io import load_output

    store = Store(str(tmp_path / "cache"))
    blob = cloudpickle.dumps(BlockOutput(obj_name="old", extras={"blob": np.zeros(1000)}))
    store.put("ab" * 32, {"artefacts.pkl.zlib": zlib.compress(blob, 1)}, meta={"stage": "Old(old)", "refs": {}})
    out, _ = load_output(store, "ab" * 32)
    assert out.obj_name == "old" and np.array_equal(out.extras["blob"], np.zeros(1000))


def keys_of(b, env, root):
    b.learn(env=env, store=Store(str(root)))
    return [r.key for r in b.last_run.records]


def test_store_policy_thresholds_are_not_part_of_keys(tmp_path, env, monkeypatch):
    first = keys_of(block(), env, tmp_path / "a")
    monkeypatch.setattr(store_policy.DEFAULT_POLICY, "min_bytes", 5)
    assert keys_of(block(), env, tmp_path / "b") == first


def test_policy_decisions_from_measured_figures():
    class FakeStore:
        root = "/nowhere"
        is_local = True  # what Store.is_local says of a local folder

        class fs:
            protocol = ("file", "local")

    policy = StorePolicy(min_bytes=1000, local_write_bps=1e6, local_read_bps=1e6)
    random_bytes = {"artefacts.pkl": np.random.default_rng(1).bytes(2_000_000)}
    files, decision = policy.decide(FakeStore, random_bytes, compute_seconds=10.0, serialise_seconds=0.01)
    assert files is random_bytes and decision == "stored"
    files, decision = policy.decide(FakeStore, random_bytes, compute_seconds=0.5, serialise_seconds=0.01)
    assert files is None and decision == "skipped: 2 MiB, 0.50 s to compute vs 4.02 s to store+load"


def test_a_lease_is_exclusive_and_a_dead_holders_lease_is_broken(tmp_path):
    store = Store(str(tmp_path / "cache"))
    key = "ab" * 32
    held = lease.acquire(store, key)
    assert held is not None and lease.acquire(store, key) is None
    held.release()
    again = lease.acquire(store, key)
    assert again is not None
    again.release()
    path = store.aux_path("leases", key[:2], key)
    with open(path, "w") as fh:
        fh.write(f"{lease._HOST} 999999999\n")  # a process of this host that does not exist
    taken = lease.acquire(store, key)
    assert taken is not None
    taken.release()


def test_a_waiting_run_loads_what_the_lease_holder_stored(tmp_path, env):
    store = Store(str(tmp_path / "cache"))
    key = keys_of(block(), env, tmp_path / "elsewhere")[0]
    EVENTS.clear()
    held = lease.acquire(store, key)

    def finish_elsewhere():  # "another run" holding the lease: stores the entry, then releases the lease
        time.sleep(0.5)
        save_output(store, key, BlockOutput(obj_name="perf", env=env.to_spec(), extras={"by": "other"}), meta={})
        held.release()

    t = threading.Thread(target=finish_elsewhere)
    t.start()
    waiter = block()
    out = waiter.learn(env=env, store=store)
    t.join()
    first = waiter.last_run.records[0]
    assert first.status == "hit" and "computed meanwhile by another run" in first.reason
    assert out.extras == {"by": "other"} and "started" not in EVENTS  # its stage never ran


@pytest.mark.slow
@pytest.mark.dask
@pytest.mark.timeout(600)
def test_two_concurrent_trials_on_two_workers_run_a_shared_stage_once(tmp_path, env):
    log = str(tmp_path / "runs.log")
    store = Store(str(tmp_path / "cache"))
    metric = WhenEvaluated(obj_name="when", verbosity=0)
    with DaskExecutor(n_workers=2) as ex:
        ex.client.wait_for_workers(2)
        ex.client.run(lambda: __import__("arlo_dag.tuners.trials"))  # both workers ready: the trials overlap
        pool = TrialPool(ex)
        inputs = pool.share([(None, env.to_spec())])
        for number in (0, 1):
            pool.submit(number, run_trial, number, block(seconds=3.0, log=log), inputs, [7], metric, store)
        results = dict(pool.next_done() for _ in range(2))
    assert all(r.status == "complete" for r in results.values()), [r.error for r in results.values()]
    assert results[0].worker != results[1].worker  # one trial per worker
    with open(log) as fh:
        assert len(fh.read().split()) == 1  # the stage ran once
    statuses = sorted(r.records[0][0]["status"] for r in results.values())
    assert statuses == ["hit", "miss"]


@pytest.mark.dask
def test_trial_pool_places_one_trial_per_free_worker_and_asks_the_cluster_once_per_ttl():
    class Client:
        calls = 0

        def nthreads(self):
            Client.calls += 1
            return {"tcp://b:1": 1, "tcp://a:1": 2}

    class Executor:
        client = Client()

        def submit(self, fn, *args, key=None, **placement):
            return (key, placement["workers"][0])

    pool = TrialPool(Executor())
    assert pool.n_slots == 3
    for tag in range(3):
        pool.submit(tag, print)
    placed = sorted(fut[1] for fut in pool._pending)
    assert placed == ["tcp://a:1", "tcp://a:1", "tcp://b:1"]  # by free threads: a has two
    assert pool.n_slots == 3 and Client.calls == 1


def test_dask_stage_tasks_are_keyed_by_cache_key_and_store_unless_forced_or_uncached(tmp_path):
    from types import SimpleNamespace

    from arlo_dag.engine.executor_dask import _task_key

    node = SimpleNamespace(name="0:gen", key="f" * 64, force=False)
    store_a, store_b = Store(str(tmp_path / "a")), Store(str(tmp_path / "b"))
    assert _task_key(node, store_a) == _task_key(node, store_a)  # two runs share the task
    assert _task_key(node, store_a) != _task_key(node, store_b)
    forced = SimpleNamespace(name="0:gen", key="f" * 64, force=True)
    uncached = SimpleNamespace(name="0:gen", key=None, force=False)
    for n, store in ((forced, store_a), (uncached, store_a), (node, None)):
        assert _task_key(n, store) != _task_key(n, store)  # a task of its own
