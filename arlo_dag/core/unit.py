""":class:`AbstractUnit`, the base of the ARLO reference's units: name, seeding, logging, parallel settings, save/load with cloudpickle.

**The unit arguments in one place.**  Every unit takes the same six-argument tail (``seeder``,
``log_mode``, ``checkpoint_log_path``, ``verbosity``, ``n_jobs``, ``job_type``, defaults in
:data:`UNIT_DEFAULTS`).  Only :class:`AbstractUnit` (and the reference's base classes whose
initialiser it documents) spells them out; a subclass that adds no meaning to them takes
``**unit_args`` and passes them on (``super().__init__(obj_name=obj_name, **unit_args)``), so a
script passes them by keyword as in ARLO, and a misspelt one is refused by ``AbstractUnit``.  A unit
that builds another with its own settings passes ``**self.unit_args()``.  :func:`check_unit_args`
is the one validation of the tail (hyper-parameters, which keep no logger, use it too).
"""

import datetime
import os
from collections.abc import Mapping
from typing import Any

import cloudpickle
import numpy as np

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.logger import Logger, check_log_mode, check_verbosity

__all__ = ["AbstractUnit", "load", "UNIT_DEFAULTS", "check_unit_args", "check_seed", "unit_args_from"]

_JOB_TYPES: dict[str, tuple[str, str]] = {"process": ("loky", "processes"), "thread": ("threading", "threads")}

#: The unit arguments every unit takes after ``obj_name``, with the ARLO reference's defaults.
UNIT_DEFAULTS: dict[str, Any] = {"seeder": 2, "log_mode": "console", "checkpoint_log_path": None, "verbosity": 3, "n_jobs": 1,
                 "job_type": "process"}


def check_seed(seed: object, what: str = "seeder") -> int:
    """Return ``seed`` as a plain int if it is a non-negative int (Python's or NumPy's; not a bool).

    Args:
        seed: the value to check.
        what (str, 'seeder'): its name, named in the error.

    Raises:
        ArloValueError: ``seed`` is not an int, or is negative.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ArloValueError(f"'{what}' must be a non-negative int, got {seed!r}.")
    return int(seed)


def check_unit_args(obj_name: object, seeder: object = 2, log_mode: object = "console",
                    checkpoint_log_path: object = None, verbosity: object = 3, n_jobs: object = 1,
                    job_type: object = "process", owner: str | None = None) -> dict[str, Any]:
    """Validate the unit arguments; return them as a dict (``seeder`` and ``n_jobs`` as plain ints).

    Args:
        obj_name (str): the unit's name (non-empty).
        seeder, log_mode, checkpoint_log_path, verbosity, n_jobs, job_type: see :class:`AbstractUnit`.
        owner (str, None): the class named in messages.

    Raises:
        ArloTypeError: ``obj_name`` is not a non-empty str, ``checkpoint_log_path`` is not None or a str.
        ArloValueError: a negative or non-int ``seeder``, ``n_jobs`` < 1, an unknown ``job_type`` or
            ``log_mode``, a ``verbosity`` outside 0..4; each message names the argument.
    """
    if not isinstance(obj_name, str) or not obj_name:
        raise ArloTypeError(f"{owner or 'AbstractUnit'}: 'obj_name' must be a non-empty str, got {obj_name!r}.")
    where = f"'{obj_name}'"
    seeder = check_seed(seeder, f"{obj_name}.seeder")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs < 1:
        raise ArloValueError(f"{where}: 'n_jobs' must be an int >= 1, got {n_jobs!r}.")
    if job_type not in _JOB_TYPES:
        raise ArloValueError(f"{where}: 'job_type' must be 'process' or 'thread', got {job_type!r}.")
    check_log_mode(log_mode, where)
    check_verbosity(verbosity, where)
    if checkpoint_log_path is not None and not isinstance(checkpoint_log_path, (str, os.PathLike)):
        raise ArloTypeError(f"{where}: 'checkpoint_log_path' must be None or a path, got {checkpoint_log_path!r}.")
    return {"seeder": seeder, "log_mode": log_mode, "checkpoint_log_path": checkpoint_log_path,
            "verbosity": verbosity, "n_jobs": int(n_jobs), "job_type": job_type}


def unit_args_from(namespace: Mapping[str, Any]) -> dict[str, Any]:
    """``obj_name`` and the six unit arguments picked by name out of ``namespace`` (a dict, typically an
    ``__init__``'s ``locals()``): how a unit whose documented signature spells the arguments out (the
    environments of the ARLO reference, with their own arguments after the tail) passes them on without
    restating them: ``BaseEnvironment.__init__(self, **unit_args_from(locals()))``.

    Args:
        namespace (dict): where the seven names are looked up.

    Raises:
        ArloTypeError: a name missing from ``namespace``.
    """
    missing = [k for k in ("obj_name", *UNIT_DEFAULTS) if k not in namespace]
    if missing:
        raise ArloTypeError(f"unit_args_from(): {missing} missing from the namespace.")
    return {k: namespace[k] for k in ("obj_name", *UNIT_DEFAULTS)}


class AbstractUnit:
    """Base of every unit of the library except :class:`Logger`.

    Args:
        obj_name (str): name of the object; also the stem of the file :meth:`save` writes.
        seeder (int, 2): non-negative seed of the local PRNG ``local_prng``.
        log_mode (str, 'console'): 'console', 'file' or 'both'.
        checkpoint_log_path (str, None): folder for the log file and for :meth:`save`.
        verbosity (int, 3): 0-4, see :class:`Logger`.
        n_jobs (int, 1): number of parallel jobs (>= 1; -1 is not supported).
        job_type (str, 'process'): 'process' or 'thread'.

    Raises:
        ArloTypeError / ArloValueError: on a bad argument, naming it (see :func:`check_unit_args`).
    """

    def __init__(self, obj_name: str, seeder: int = 2, log_mode: str = "console",
                 checkpoint_log_path: str | None = None, verbosity: int = 3, n_jobs: int = 1,
                 job_type: str = "process") -> None:
        args = check_unit_args(obj_name, seeder=seeder, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                               verbosity=verbosity, n_jobs=n_jobs, job_type=job_type, owner=type(self).__name__)
        self.obj_name = obj_name
        self.seeder = args["seeder"]
        self.local_prng = np.random.default_rng(self.seeder)
        self.n_jobs = args["n_jobs"]
        self.job_type = job_type
        self.backend, self.prefer = _JOB_TYPES[job_type]
        self.log_mode = log_mode
        self.checkpoint_log_path = checkpoint_log_path
        self.verbosity = verbosity
        self.logger = Logger(name_obj_logging=obj_name, verbosity=verbosity, mode=log_mode,
                             log_path=checkpoint_log_path)

    def unit_args(self, **overrides: Any) -> dict[str, Any]:
        """This unit's six unit arguments as a dict (``overrides`` replace some), for building another
        unit with the same settings: ``BasePolicy(..., obj_name=..., **self.unit_args())``.

        Args:
            **overrides: new values for some of the six.

        Raises:
            ArloTypeError: an override that is not a unit argument.
        """
        args = {name: getattr(self, name) for name in UNIT_DEFAULTS}
        unknown = set(overrides) - set(UNIT_DEFAULTS)
        if unknown:
            raise ArloTypeError(f"{type(self).__name__}.unit_args(): not unit arguments: {sorted(unknown)}.")
        return {**args, **overrides}

    def set_local_prng(self, new_seeder: int) -> None:
        """Set ``seeder`` to ``new_seeder`` and create a new local PRNG from it.

        Args:
            new_seeder (int): the new non-negative seed.

        Raises:
            ArloValueError: ``new_seeder`` is not a non-negative int.
        """
        self.seeder = check_seed(new_seeder, f"{self.obj_name}.seeder")
        self.local_prng = np.random.default_rng(self.seeder)

    def update_verbosity(self, new_verbosity: int) -> None:
        """Change the verbosity of this object and of its logger.

        Args:
            new_verbosity (int): 0..4, see :class:`Logger`.

        Raises:
            ArloValueError: ``new_verbosity`` outside 0..4.
        """
        self.logger = Logger(name_obj_logging=self.obj_name, verbosity=new_verbosity, mode=self.log_mode,
                             log_path=self.checkpoint_log_path)
        self.verbosity = new_verbosity

    def _save_copy(self) -> object:
        """The object that :meth:`save` pickles; subclasses drop heavy members here."""
        return self

    def save(self) -> str | None:
        """Pickle this object (cloudpickle) to ``checkpoint_log_path/<obj_name>_<time>.pkl``.

        Returns:
            str or None: the path written, or None when ``checkpoint_log_path`` is not set
            (nothing is saved then, as the reference says).
        """
        if self.checkpoint_log_path is None:
            self.logger.warning("'checkpoint_log_path' is not set: the object is not saved.")
            return None
        os.makedirs(self.checkpoint_log_path, exist_ok=True)
        stamp = datetime.datetime.now().strftime("%H_%M_%S__%d_%m_%Y__%f")
        path = os.path.join(self.checkpoint_log_path, f"{self.obj_name}_{stamp}.pkl")
        tmp = path + ".tmp"
        with open(tmp, "wb") as fh:
            cloudpickle.dump(self._save_copy(), fh)
        os.replace(tmp, path)
        return path

    def __repr__(self) -> str:
        return f"{type(self).__name__}(obj_name={self.obj_name!r})"


def load(pickled_file_path: str | os.PathLike[str]) -> Any:
    """Load and return an object written by :meth:`AbstractUnit.save`.

    Args:
        pickled_file_path (str): the file :meth:`AbstractUnit.save` returned.

    Raises:
        FileNotFoundError: when the file does not exist.
    """
    with open(pickled_file_path, "rb") as fh:
        return cloudpickle.load(fh)
