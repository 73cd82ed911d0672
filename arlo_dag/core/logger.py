"""The :class:`Logger` of the ARLO reference: verbosity 0-4, console and/or file output.

Messages look like ``[18-12-2021, 16:39:48][INFO, OnlinePipeline]: Learning the online RL pipeline...``.

One deliberate difference from the reference: errors are written at every verbosity >= 1 (the
reference writes them only at >= 3).  Automatic blocks run their tuners at verbosity 1, and an error a
block means to say loudly must not be silent there; verbosity 0 still writes only exceptions.
"""

import datetime
import os
import sys
from typing import TypeVar

from arlo_dag.core.errors import ArloValueError

__all__ = ["Logger", "LEVEL_THRESHOLD", "check_verbosity", "check_log_mode"]

# The minimum verbosity at which each level is written (as in the ARLO reference, except ERROR: 1 here, 3 there).
LEVEL_THRESHOLD: dict[str, int] = {"EXCEPTION": 0, "INFO": 1, "ERROR": 1, "WARNING": 2, "DEBUG": 4}
_MODES = ("console", "file", "both")

_T = TypeVar("_T")


def check_verbosity(verbosity: _T, owner: str) -> _T:
    """Return ``verbosity`` if it is an int in 0..4.

    Args:
        verbosity (int): the value to check.
        owner (str): who is asking, named in the error.

    Returns:
        int: ``verbosity`` unchanged.

    Raises:
        ArloValueError: ``verbosity`` is not an int (a bool is not) or lies outside 0..4.
    """
    if not isinstance(verbosity, int) or isinstance(verbosity, bool) or not 0 <= verbosity <= 4:
        raise ArloValueError(f"{owner}: 'verbosity' must be an int in 0..4, got {verbosity!r}.")
    return verbosity


def check_log_mode(mode: _T, owner: str, what: str = "log_mode") -> _T:
    """Return ``mode`` if it is 'console', 'file' or 'both'.

    Args:
        mode (str): the value to check.
        owner (str): who is asking, named in the error.
        what (str, 'log_mode'): the argument's name, named in the error.

    Returns:
        str: ``mode`` unchanged.

    Raises:
        ArloValueError: ``mode`` is none of the three.
    """
    if mode not in _MODES:
        raise ArloValueError(f"{owner}: '{what}' must be one of {_MODES}, got {mode!r}.")
    return mode


class Logger:
    """Log messages of one object at a chosen verbosity.

    Args:
        name_obj_logging (str): name of the object being logged; it appears in every message.
        verbosity (int, 3): 0 logs only exceptions, >=1 adds infos and errors, >=2 warnings,
            >=4 debug messages (3 adds nothing over 2 here: the reference's errors-at-3 moved to 1).
        mode (str, 'console'): 'console', 'file' or 'both'.
        log_path (str, None): folder of the log file (mode 'file' or 'both'); without it no file
            is written.  The file is named ``ARLO_<H_M_S_d_m_Y>.log``.

    Raises:
        ArloValueError: on a verbosity outside 0-4 or an unknown mode.

    Its methods ``info``, ``warning``, ``error``, ``debug`` and ``exception`` each take one message
    (any object, written with ``str``) and write it at their level when the verbosity allows it
    (see :data:`LEVEL_THRESHOLD`).
    """

    def __init__(self, name_obj_logging: object, verbosity: int = 3, mode: str = "console",
                 log_path: str | None = None) -> None:

        check_verbosity(verbosity, f"Logger of '{name_obj_logging}'")
        check_log_mode(mode, f"Logger of '{name_obj_logging}'", what="mode")
        self.name_obj_logging = str(name_obj_logging)
        self.verbosity = verbosity
        self.mode = mode
        self.log_path = log_path
        self._file_name: str | None = None
        if mode in ("file", "both") and log_path is not None:
            stamp = datetime.datetime.now().strftime("%H_%M_%S_%d_%m_%Y")
            self._file_name = os.path.join(log_path, f"ARLO_{stamp}.log")

    def _format(self, msg: object, log_level: str) -> str:
        now = datetime.datetime.now().strftime("%d-%m-%Y, %H:%M:%S")
        return f"[{now}][{log_level}, {self.name_obj_logging}]: {msg}"

    def _to_console(self, msg: object, log_level: str) -> None:
        print(self._format(msg, log_level), file=sys.stderr if log_level in ("ERROR", "EXCEPTION") else sys.stdout)

    def _to_file(self, msg: object, log_level: str) -> None:
        if self._file_name is None:
            return
        os.makedirs(os.path.dirname(self._file_name), exist_ok=True)
        with open(self._file_name, "a", encoding="utf-8") as fh:
            fh.write(self._format(msg, log_level) + "\n")

    def _log(self, msg: object, log_level: str) -> None:
        if self.verbosity < LEVEL_THRESHOLD[log_level]:
            return
        if self.mode in ("console", "both"):
            self._to_console(msg, log_level)
        if self.mode in ("file", "both"):
            self._to_file(msg, log_level)

    def info(self, msg: object) -> None:
        self._log(msg, "INFO")

    def warning(self, msg: object) -> None:
        self._log(msg, "WARNING")

    def error(self, msg: object) -> None:
        self._log(msg, "ERROR")

    def debug(self, msg: object) -> None:
        self._log(msg, "DEBUG")

    def exception(self, msg: object) -> None:
        self._log(msg, "EXCEPTION")
