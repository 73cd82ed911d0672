"""Issue 10 clean-ups of the base units: errors always logged, the unit arguments in one place."""

import pytest

from arlo_dag import ArloTypeError, ArloValueError
from arlo_dag.core.logger import Logger
from arlo_dag.core.unit import UNIT_DEFAULTS, AbstractUnit, check_unit_args


@pytest.mark.parametrize("verbosity", [1, 2, 3, 4])
def test_errors_are_printed_at_every_verbosity_from_one(verbosity, capsys):
    Logger("x", verbosity=verbosity).error("loud")
    assert "[ERROR, x]: loud" in capsys.readouterr().err


def test_verbosity_zero_prints_only_exceptions(capsys):
    log = Logger("x", verbosity=0)
    log.error("e")
    log.info("i")
    log.exception("boom")
    out = capsys.readouterr()
    assert "boom" in out.err and "[ERROR" not in out.err and out.out == ""


def test_warnings_and_debug_keep_their_thresholds(capsys):
    Logger("x", verbosity=1).warning("w")
    Logger("x", verbosity=3).debug("d")
    assert capsys.readouterr().out == ""
    Logger("x", verbosity=2).warning("w")
    assert "[WARNING, x]: w" in capsys.readouterr().out


def test_unit_args_round_trip_and_overrides():
    unit = AbstractUnit(obj_name="u", seeder=4, verbosity=1, n_jobs=2, job_type="thread")
    assert unit.unit_args() == {**UNIT_DEFAULTS, "seeder": 4, "verbosity": 1, "n_jobs": 2, "job_type": "thread"}
    assert AbstractUnit(obj_name="v", **unit.unit_args(seeder=9)).seeder == 9
    with pytest.raises(ArloTypeError, match="not unit arguments"):
        unit.unit_args(verbosityy=0)


@pytest.mark.parametrize("bad, match", [({"seeder": -1}, "seeder"), ({"n_jobs": 0}, "n_jobs"),
                                        ({"job_type": "gpu"}, "job_type"), ({"log_mode": "radio"}, "log_mode"),
                                        ({"verbosity": 9}, "verbosity")])
def test_check_unit_args_names_the_bad_argument(bad, match):
    with pytest.raises(ArloValueError, match=match):
        check_unit_args("u", **bad)
    with pytest.raises(ArloValueError, match=match):
        AbstractUnit(obj_name="u", **bad)
    with pytest.raises(ArloTypeError, match="checkpoint_log_path"):
        check_unit_args("u", checkpoint_log_path=3)
