"""The logger: errors printed at every verbosity from one, verbosity zero prints only exceptions, warnings
and debug keep their thresholds."""

import pytest

from arlo_dag.core.logger import Logger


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
