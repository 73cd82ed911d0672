"""The cache and its runs: entries record their stage and pipeline, reads record the last use,
``cache ls|gc|rm|clear`` on the command line."""

import os
import subprocess
import sys
import time

import pytest

from arlo_dag import CacheError, Store
from arlo_dag.app.cli import main
from arlo_dag.engine.cache_admin import parse_duration

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
K1, K2, K3 = "ab" + "1" * 62, "ab" + "2" * 62, "cd" + "3" * 62


def _filled(tmp_path):
    store = Store(str(tmp_path / "c"))
    store.put(K1, {"a.bin": b"x" * 10}, meta={"stage": "Gen(gen)", "pipeline": "pipe"})
    store.put(K2, {"a.bin": b"y" * 2000}, meta={"stage": "FQI(fqi)", "pipeline": "pipe"})
    store.put(K3, {"a.bin": b"z"}, meta={"stage": "Old(old)"})  # an entry written before pipelines were recorded
    return store


def test_entries_carry_stage_pipeline_and_last_use(tmp_path):
    store = _filled(tmp_path)
    by_key = {e.key: e for e in store.entries()}
    assert (by_key[K1].stage, by_key[K1].pipeline, by_key[K1].size) == ("Gen(gen)", "pipe", 10)
    assert by_key[K3].pipeline == ""
    before = by_key[K1].last_used
    time.sleep(0.05)
    assert store.get(K1) is not None
    after = {e.key: e for e in store.entries()}[K1].last_used
    assert after > before and after >= by_key[K1].created


def test_gc_removes_what_was_not_used_since(tmp_path):
    store = _filled(tmp_path)
    now = time.time()
    assert store.gc(3600, now=now) == []
    store.get(K1)
    removed = store.gc(10, now=now + 3600 + 5)
    assert {e.key for e in removed} == {K1, K2, K3}
    assert store.entries() == []
    with pytest.raises(CacheError, match="older_than"):
        store.gc(-1)


def test_resolve_key_by_prefix(tmp_path):
    store = _filled(tmp_path)
    assert store.resolve_key(K3[:8]) == K3
    with pytest.raises(CacheError, match="2 cache entries.*more digits"):
        store.resolve_key("ab")
    with pytest.raises(CacheError, match="No cache entry"):
        store.resolve_key("ef")


@pytest.mark.parametrize("text, seconds", [("90s", 90), ("30m", 1800), ("12h", 43200), ("7d", 604800),
                                           ("2w", 1209600), ("5", 5)])
def test_durations(text, seconds):
    assert parse_duration(text) == seconds


def test_bad_duration():
    with pytest.raises(CacheError, match="not a duration"):
        parse_duration("7 days")


def test_ls_rm_gc_on_the_command_line(tmp_path, capsys):
    store = _filled(tmp_path)
    cache = store.root
    assert main(["cache", "ls", "--cache-dir", cache]) == 0
    out = capsys.readouterr().out
    assert "stage" in out and "pipeline" in out and "last use" in out
    line = next(x for x in out.splitlines() if x.startswith(K2[:16]))
    assert "FQI(fqi)" in line and "pipe" in line and "2.0 KiB" in line
    assert "3 entries" in out
    assert main(["cache", "rm", K3[:10], "--cache-dir", cache]) == 0
    assert {e.key for e in store.entries()} == {K1, K2}
    assert main(["cache", "rm", "ab", "--cache-dir", cache]) == 2  # ambiguous: nothing removed
    assert len(store.entries()) == 2
    assert main(["cache", "gc", "--older-than", "7d", "--cache-dir", cache]) == 0
    assert len(store.entries()) == 2
    assert "removed 0 entries" in capsys.readouterr().out


@pytest.mark.slow
def test_ls_names_the_pipeline_from_plan_records(tmp_path, small_pipeline, capsys):
    from stages import BaseCarOnHill

    store = Store(str(tmp_path / "c"))
    pipe = small_pipeline(n_samples=50, name="recorded")
    pipe.learn(env=BaseCarOnHill(obj_name="e", verbosity=0), store=store)
    entries = store.entries()
    assert entries and all(e.pipeline == "recorded" for e in entries)
    assert main(["cache", "ls", "--cache-dir", store.root]) == 0
    assert capsys.readouterr().out.count("recorded") == len(entries)


def _cli(*args):
    env = {**os.environ, "PYTHONPATH": ROOT}
    return subprocess.run([sys.executable, "-m", "arlo_dag", *args], capture_output=True, text=True, env=env,
                          stdin=subprocess.DEVNULL, timeout=120)


@pytest.mark.slow
def test_clear_asks_and_refuses_without_a_terminal(tmp_path):
    store = _filled(tmp_path)
    out = _cli("cache", "clear", "--cache-dir", store.root)
    assert out.returncode == 2 and "--yes" in out.stderr
    assert len(store.entries()) == 3
    out = _cli("cache", "clear", "--yes", "--cache-dir", store.root)
    assert out.returncode == 0 and "cleared 3 entries" in out.stdout
    assert store.entries() == []


def test_clear_asks_on_a_terminal(tmp_path, monkeypatch, capsys):
    store = _filled(tmp_path)
    monkeypatch.setattr(sys.stdin, "isatty", lambda: True, raising=False)
    monkeypatch.setattr("builtins.input", lambda prompt: "n")
    assert main(["cache", "clear", "--cache-dir", store.root]) == 1
    assert len(store.entries()) == 3
    monkeypatch.setattr("builtins.input", lambda prompt: "y")
    assert main(["cache", "clear", "--cache-dir", store.root]) == 0
    assert store.entries() == []


def test_ls_falls_back_on_plan_records_for_older_entries(tmp_path, capsys):
    import json

    store = _filled(tmp_path)
    os.makedirs(os.path.dirname(store.aux_path("plans", "old_pipe.json")), exist_ok=True)
    with open(store.aux_path("plans", "old_pipe.json"), "w") as fh:
        json.dump({"plan": "old_pipe", "nodes": {"0:old": {"key": K3}}, "code": {}}, fh)
    assert main(["cache", "ls", "--cache-dir", store.root]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith(K3[:16]))
    assert "old_pipe" in line


def test_ls_and_size_break_the_store_down_by_kind(tmp_path, capsys):
    store = _filled(tmp_path)
    store.put("ef" + "4" * 62, {"state.pkl": b"p" * 300}, meta={"stage": "FQI(fqi) @n_iterations=2",
                                                              "continuation": {"family": "f" * 64, "value": 2}})
    store.put("ef" + "5" * 62, {"train_data.parquet": b"d" * 500}, meta={"stage": "Gen(gen)"})
    store.put("ef" + "6" * 62, {"artefacts.pkl": b"e" * 7}, meta={"stage": "DiscountedReward(dr)"})
    os.makedirs(store.aux_path("observed", "ab"), exist_ok=True)
    with open(store.aux_path("observed", "ab", K1 + ".json"), "w") as fh:
        fh.write("{}" * 20)
    assert main(["cache", "size", "--cache-dir", store.root]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines()[2:] if line.strip()}
    assert rows["datasets"][:2] == ["1", "500"] and rows["points"][:2] == ["1", "300"]
    assert rows["evaluations"][:2] == ["1", "7"] and rows["other"] == ["3", "2.0", "KiB"]
    assert "observed index" in out and "40 B" in out and "size cap: 5.0 GiB" in out
    assert main(["cache", "ls", "--cache-dir", store.root]) == 0
    out = capsys.readouterr().out
    assert "kind" in out and "points" in out and "6 entries" in out


def test_show_prints_an_entry_s_manifest_and_its_observed_inputs(tmp_path, capsys):
    store = Store(str(tmp_path / "c"))
    observed = [{"kind": "file", "path": "/data/x.csv", "size": 12, "mtime_ns": 1, "sha256": "a" * 64},
                {"kind": "env", "name": "MY_FLAG", "digest": None}]
    store.put(K1, {"artefacts.pkl": b"0123456789abcdef" * 8192, "train_data.parquet": b"d" * 10},
              meta={"stage": "FQI(fqi)", "pipeline": "pipe", "seconds": 1.25, "refs": {}, "observed": observed})
    assert main(["cache", "show", K1[:10], "--cache-dir", store.root]) == 0
    out = capsys.readouterr().out
    assert K1 in out and "FQI(fqi)" in out and "pipe" in out and "1.250" in out
    line = next(x for x in out.splitlines() if "artefacts.pkl" in x)
    assert "cloudpickle, zstd" in line and "128.0 KiB raw" in line
    assert "Parquet (its own codec)" in out
    assert "2 run-time inputs" in out and "/data/x.csv" in out and "MY_FLAG" in out
    assert main(["cache", "show", "ff", "--cache-dir", store.root]) == 2  # no such key


def test_gc_older_than_dry_run_removes_nothing_and_gc_needs_a_criterion(tmp_path, capsys):
    store = _filled(tmp_path)
    assert main(["cache", "gc", "--older-than", "0s", "--dry-run", "--cache-dir", store.root]) == 0
    assert "would remove 3 entries" in capsys.readouterr().out and len(store.entries()) == 3
    assert main(["cache", "gc", "--cache-dir", store.root]) == 2
    assert "--older-than AGE, --max-size SIZE" in capsys.readouterr().err
