"""A key does not depend on where the framework is installed: the same code, checked out in two folders,
plans the default pipeline under the same keys (fresh processes).  The folders of the interpreter, the
libraries and the framework only decide whose reads are recorded; they are not inputs of a stage."""

import os
import pathlib
import re
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _checkout(folder):
    for part in ("arlo_dag", "stages", "pipelines"):
        shutil.copytree(ROOT / part, folder / part, ignore=shutil.ignore_patterns("__pycache__"))
    return folder


def _plan_keys(checkout, store):
    env = {**os.environ, "PYTHONPATH": str(checkout), "PYTHONDONTWRITEBYTECODE": "1"}
    done = subprocess.run([sys.executable, "-m", "arlo_dag", "run", "--explain", "--no-progress", "--cache-dir",
                           str(store)], cwd=checkout, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    keys = re.findall(r"^\s+\S+\((\w+)\)\s+miss\s+([0-9a-f]{12})", done.stdout, flags=re.M)
    assert len(keys) == 5, done.stdout  # the default pipeline's five stages
    return keys


@pytest.mark.slow
def test_the_same_code_in_two_folders_plans_the_same_keys(tmp_path):
    one = _plan_keys(_checkout(tmp_path / "one"), tmp_path / "store")
    other = _plan_keys(_checkout(tmp_path / "elsewhere" / "two"), tmp_path / "store")
    assert one == other
