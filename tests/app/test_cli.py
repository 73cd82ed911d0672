"""`python -m arlo_dag run FILE`: a second run is all hits, a bad pipeline file is refused with the reason,
``--seed`` changes the keys, an unreachable scheduler fails fast."""

import json
import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

PIPELINE = '''
from tests.conftest import make_small_offline_pipeline
from stages import BaseCarOnHill
pipeline = make_small_offline_pipeline(n_samples=200)
env = BaseCarOnHill(obj_name="c", verbosity=0)
'''


def run_cli(*args, cwd):
    env = {**os.environ, "PYTHONPATH": ROOT}
    return subprocess.run([sys.executable, "-m", "arlo_dag", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


@pytest.mark.slow
def test_run_twice_second_is_all_hits(tmp_path):
    (tmp_path / "p.py").write_text(PIPELINE)
    first = run_cli("run", "p.py", "--cache-dir", "c", "--run-dir", "r1", "--no-progress", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    second = run_cli("run", "p.py", "--cache-dir", "c", "--run-dir", "r2", "--no-progress", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    assert "5/5 stages from the cache" in second.stdout
    results = json.loads((tmp_path / "r2" / "results.json").read_text())
    assert [s["status"] for s in results["runs"][0]["stages"]] == ["hit"] * 5
    assert results["runs"][0]["evaluation"]["eval_mean"] == json.loads(
        (tmp_path / "r1" / "results.json").read_text())["runs"][0]["evaluation"]["eval_mean"]
    ls = run_cli("cache", "ls", "--cache-dir", "c", cwd=tmp_path)
    n = int(re.search(r"(\d+) entries", ls.stdout).group(1))
    assert n >= 5  # a stage may keep more than its output (FQI keeps its iterations)
    for record in results["runs"][0]["stages"]:
        assert record["key"][:16] in ls.stdout
    clear = run_cli("cache", "clear", "--yes", "--cache-dir", "c", cwd=tmp_path)
    assert f"cleared {n}" in clear.stdout
    assert "0 entries" in run_cli("cache", "size", "--cache-dir", "c", cwd=tmp_path).stdout


@pytest.mark.slow
@pytest.mark.parametrize("content, message", [("x = 1\n", "defines no 'pipeline'"), ("import nope\n", "failed to import")])
def test_bad_pipeline_file(tmp_path, content, message):
    (tmp_path / "bad.py").write_text(content)
    out = run_cli("run", "bad.py", "--cache-dir", "c", cwd=tmp_path)
    assert out.returncode == 2 and message in out.stderr


@pytest.mark.slow
def test_seed_option_changes_the_keys(tmp_path):
    (tmp_path / "p.py").write_text(PIPELINE)
    run_cli("run", "p.py", "--cache-dir", "c", "--run-dir", "r1", "--no-progress", cwd=tmp_path)
    out = run_cli("run", "p.py", "--cache-dir", "c", "--run-dir", "r2", "--seed", "7", "--no-progress", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "0/5 stages from the cache" in out.stdout


@pytest.mark.slow
def test_unreachable_scheduler_fails_fast(tmp_path):
    (tmp_path / "p.py").write_text(PIPELINE)
    out = run_cli("run", "p.py", "--scheduler", "tcp://127.0.0.1:1", "--cache-dir", "c", cwd=tmp_path)
    assert out.returncode == 2 and "tcp://127.0.0.1:1" in out.stderr
