"""The compat suite: every code example of the ARLO reference and scripts in ARLO's style,
unchanged except for imports and (tiny) budgets.  Each test runs in its own tmp dir with its own store."""

import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(autouse=True)
def _isolated_run(tmp_path, monkeypatch):
    """ARLO scripts write where they run (run dirs, saved agents, logs): keep all of it in tmp_path,
    and point the default store (``store=None``) at a fresh cache there."""
    monkeypatch.setenv("ARLO_DAG_CACHE", str(tmp_path / "arlo_cache"))
    monkeypatch.chdir(tmp_path)
    yield
