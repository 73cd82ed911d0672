"""ruff's rules (``[tool.ruff]`` in ``pyproject.toml``: style, imports, bugbear and McCabe complexity)
hold over the package, the block library, the example pipelines and the tests."""

import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_ruff_finds_nothing():
    ruff = shutil.which("ruff") or str(pathlib.Path(sys.executable).with_name("ruff"))
    if not pathlib.Path(ruff).exists():
        pytest.skip("ruff is not installed (it is in the [test] extra)")
    done = subprocess.run([ruff, "check", "--quiet", "arlo_dag", "stages", "pipelines", "tests"], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
