"""The exceptions arlo_dag raises: one hierarchy under :class:`ArloError`.

Where the ARLO reference returns ``None`` or ``False`` on failure, arlo_dag raises one of these,
naming the unit, the argument and what was expected.  Every class also derives from the builtin
exception a Python user would reach for (``ValueError``, ``TypeError``, ``RuntimeError``), so
``except ValueError`` keeps working.
"""

__all__ = [
    "CacheEntryUnreadableError",
    "ArloError",
    "ArloValueError",
    "ArloTypeError",
    "HyperParameterError",
    "DataSetError",
    "PipelineConsistencyError",
    "CapabilityError",
    "StageError",
    "CacheError",
    "PipelineFileError",
    "SchedulerUnreachableError",
]


class ArloError(Exception):
    """Base class of every error raised by arlo_dag."""


class ArloValueError(ArloError, ValueError):
    """An argument has the right type but a value that is not allowed."""


class ArloTypeError(ArloError, TypeError):
    """An argument has the wrong type."""


class HyperParameterError(ArloValueError):
    """A hyper-parameter has a bad range, a value outside its range, or cannot be mutated."""


class DataSetError(ArloValueError):
    """A dataset is malformed: columns of different lengths, wrong shapes, NaN where none is allowed."""


class PipelineConsistencyError(ArloValueError):
    """A pipeline breaks one of the consistency rules of the reference (order, counts, kinds)."""


class CapabilityError(ArloValueError):
    """A block does not fit the problem: online/offline, or the action/observation spaces."""


class StageError(ArloError, RuntimeError):
    """A stage failed while running (for example a learning run that produced NaN)."""


class CacheError(ArloError, RuntimeError):
    """The store could not be read or written."""


class CacheEntryUnreadableError(CacheError):
    """A valid store entry could not be loaded here (typically a module missing on this worker); it is kept."""


class PipelineFileError(ArloValueError):
    """A pipeline file could not be loaded or defines no pipeline."""


class SchedulerUnreachableError(ArloError, ConnectionError):
    """A Dask scheduler address did not answer."""
