"""The base unit: the Logger's format, levels and file; save() and load(); a per-unit, reseedable local
PRNG; the LQG controller's noise only in the evaluation phase."""

import re

import numpy as np
import pytest

from arlo_dag import ArloValueError, Logger, load
from stages import LQG


def test_logger_format_levels_and_file(tmp_path, capsys):
    log = Logger(name_obj_logging="OnlinePipeline", verbosity=1, mode="both", log_path=str(tmp_path))
    log.info("Learning the online RL pipeline...")
    log.debug("hidden at verbosity 1")
    out = capsys.readouterr().out
    assert re.match(r"\[\d\d-\d\d-\d{4}, \d\d:\d\d:\d\d\]\[INFO, OnlinePipeline\]: Learning the online RL pipeline\.\.\.",
                    out)
    assert "hidden" not in out
    files = list(tmp_path.glob("ARLO_*.log"))
    assert len(files) == 1 and "Learning the online" in files[0].read_text()
    with pytest.raises(ArloValueError, match="verbosity"):
        Logger(name_obj_logging="x", verbosity=7)


def test_save_and_load_round_trip(tmp_path):
    env = LQG(obj_name="lqg", checkpoint_log_path=str(tmp_path), verbosity=0)
    path = env.save()
    back = load(path)
    assert isinstance(back, LQG) and np.array_equal(back.A, env.A)
    assert LQG(obj_name="nosave", verbosity=0).save() is None  # no checkpoint_log_path: nothing saved


def test_local_prng_is_per_unit_and_reseedable():
    a, b = LQG(obj_name="a", seeder=5, verbosity=0), LQG(obj_name="b", seeder=5, verbosity=0)
    assert np.array_equal(a.reset(), b.reset())
    a.set_local_prng(6)
    assert not np.array_equal(a.reset(), b.reset())
    with pytest.raises(ArloValueError, match="seeder"):
        a.set_local_prng(-1)


def test_lqg_controller_noise_only_in_eval_phase():
    env = LQG(obj_name="lqg", controller_noise=np.eye(1) * 0.5, env_noise=np.eye(1) * 1e-12, max_pos=10,
              max_action=10, verbosity=0)
    env.reset(state=np.zeros(1))
    s, _, _, _ = env.step(np.ones(1))
    assert np.isclose(s[0], 1.0, atol=1e-4)
    env.set_params({"is_eval_phase": True})
    env.reset(state=np.zeros(1))
    s, _, _, _ = env.step(np.ones(1))
    assert not np.isclose(s[0], 1.0, atol=1e-3)
    assert env.to_spec().build().is_eval_phase  # set_params is part of the recipe
