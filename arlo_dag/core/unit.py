""":class:`AbstractUnit` (§4): name, seeding, logging, parallel settings, save/load with cloudpickle."""

import datetime
import os

import cloudpickle
import numpy as np

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.logger import Logger

__all__ = ["AbstractUnit", "load"]

_JOB_TYPES = {"process": ("loky", "processes"), "thread": ("threading", "threads")}


def check_seed(seed, what="seeder"):
    """Return ``seed`` if it is a non-negative int, else raise ArloValueError naming ``what``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ArloValueError(f"'{what}' must be a non-negative int, got {seed!r}.")
    return int(seed)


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
        ArloTypeError / ArloValueError: on a bad argument, naming it.
    """

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3,
                 n_jobs=1, job_type="process"):
        if not isinstance(obj_name, str) or not obj_name:
            raise ArloTypeError(f"{type(self).__name__}: 'obj_name' must be a non-empty str, got {obj_name!r}.")
        self.obj_name = obj_name
        self.seeder = check_seed(seeder, f"{obj_name}.seeder")
        self.local_prng = np.random.default_rng(self.seeder)
        if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs < 1:
            raise ArloValueError(f"'{obj_name}': 'n_jobs' must be an int >= 1, got {n_jobs!r}.")
        self.n_jobs = int(n_jobs)
        if job_type not in _JOB_TYPES:
            raise ArloValueError(f"'{obj_name}': 'job_type' must be 'process' or 'thread', got {job_type!r}.")
        self.job_type = job_type
        self.backend, self.prefer = _JOB_TYPES[job_type]
        self.log_mode = log_mode
        self.checkpoint_log_path = checkpoint_log_path
        self.verbosity = verbosity
        self.logger = Logger(name_obj_logging=obj_name, verbosity=verbosity, mode=log_mode,
                             log_path=checkpoint_log_path)

    def set_local_prng(self, new_seeder):
        """Set ``seeder`` to ``new_seeder`` and create a new local PRNG from it."""
        self.seeder = check_seed(new_seeder, f"{self.obj_name}.seeder")
        self.local_prng = np.random.default_rng(self.seeder)

    def update_verbosity(self, new_verbosity):
        """Change the verbosity of this object and of its logger."""
        self.logger = Logger(name_obj_logging=self.obj_name, verbosity=new_verbosity, mode=self.log_mode,
                             log_path=self.checkpoint_log_path)
        self.verbosity = new_verbosity

    def _save_copy(self):
        """The object that :meth:`save` pickles; subclasses drop heavy members here."""
        return self

    def save(self):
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

    def __repr__(self):
        return f"{type(self).__name__}(obj_name={self.obj_name!r})"


def load(pickled_file_path):
    """Load and return an object written by :meth:`AbstractUnit.save`.

    Raises:
        FileNotFoundError: when the file does not exist.
    """
    with open(pickled_file_path, "rb") as fh:
        return cloudpickle.load(fh)
