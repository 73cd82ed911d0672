"""Fixtures shared by the engine's tests."""

import pytest


@pytest.fixture
def store_user(monkeypatch, tmp_path):
    """This test's user: a per-user key file under its own config folder, no configured secret, no trust in
    unsigned stores from the environment.

    Returns:
        The user's config folder (``XDG_CONFIG_HOME``), ``tmp_path / "alice-config"``.
    """
    from arlo_dag.engine.store_signing import KEY_FILE_ENV, SECRET_ENV

    monkeypatch.delenv(SECRET_ENV, raising=False)
    monkeypatch.delenv(KEY_FILE_ENV, raising=False)
    monkeypatch.delenv("ARLO_DAG_TRUST_UNSIGNED_STORE", raising=False)
    config = tmp_path / "alice-config"
    monkeypatch.setenv("XDG_CONFIG_HOME", str(config))
    return config
