"""Hyper-parameters (§22): :class:`Real`, :class:`Integer`, :class:`Categorical`.

They are plain, validated, picklable value objects.  Both tuners read the same objects: the genetic
tuner calls :meth:`HyperParameter.mutate`, the Optuna tuner reads
:meth:`HyperParameter.to_optuna_distribution`.
"""

import copy

import numpy as np

from arlo_dag.core.errors import HyperParameterError
from arlo_dag.core.unit import AbstractUnit

__all__ = ["HyperParameter", "Numerical", "Real", "Integer", "Categorical"]

_MUTATION_TYPES = ("perturbation", "mutation")


class HyperParameter(AbstractUnit):
    """Base of all hyper-parameters.

    Args:
        hp_name (str): the exact name of the parameter in the block that uses it.
        current_actual_value (object): its current value.
        obj_name (str): name of this object.
        to_mutate (bool, False): True if tuners may change it.
        (and the :class:`AbstractUnit` arguments)

    Members:
        block_owner_flag (int, None): index of the owning block inside a pipeline (§6).
    """

    def __init__(self, hp_name, current_actual_value, obj_name, seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process", to_mutate=False):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        if not isinstance(hp_name, str) or not hp_name:
            raise HyperParameterError(f"HyperParameter '{obj_name}': 'hp_name' must be a non-empty str.")
        if not isinstance(to_mutate, bool):
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'to_mutate' must be a bool, got {to_mutate!r}.")
        self.hp_name = hp_name
        self.current_actual_value = current_actual_value
        self.to_mutate = to_mutate
        self.block_owner_flag = None

    def _check_mutable(self):
        if not self.to_mutate:
            raise HyperParameterError(f"HyperParameter '{self.hp_name}' has 'to_mutate' False: it cannot be mutated.")

    def mutate(self, first_mutation, rng=None):
        """Draw a new ``current_actual_value`` in place (see subclasses).

        Args:
            first_mutation (bool): True the first time the parameter is mutated.
            rng (numpy.random.Generator, None): the generator to draw from; default ``local_prng``.

        Raises:
            HyperParameterError: when ``to_mutate`` is False.
        """
        raise NotImplementedError

    def to_optuna_distribution(self):
        """The ``optuna.distributions`` object spanning this parameter's values."""
        raise NotImplementedError

    def value_from_optuna(self, suggested):
        """Map a value suggested by Optuna for :meth:`to_optuna_distribution` back to a value."""
        return suggested

    def with_value(self, value):
        """Return a copy of this hyper-parameter whose ``current_actual_value`` is ``value``."""
        new = copy.copy(self)
        new.current_actual_value = value
        new._validate_value()
        return new

    def _validate_value(self):
        pass

    def __repr__(self):
        return f"{type(self).__name__}({self.hp_name}={self.current_actual_value!r}, to_mutate={self.to_mutate})"


class Numerical(HyperParameter):
    """Base of numeric hyper-parameters.

    Args:
        range_of_values (list, None): ``[low, high]``; required when ``to_mutate`` is True.
        type_of_mutation (str, 'perturbation'): 'perturbation' (after the first mutation, new values
            are drawn in ``value * [0.8, 1.2]`` clipped to the range) or 'mutation' (always the whole
            range).

    ``current_actual_value`` is a number, or None (§22.1: "it can be anything"; blocks read None
    as "unset", e.g. SAC's ``target_entropy`` or an unused ``n_steps``).  A mutation of a None
    value draws from the whole ``range_of_values``.

    Raises:
        HyperParameterError: a range that is not two numbers, a reversed range, a value (other than
            None) that is not a number or lies outside the range, an unknown ``type_of_mutation``;
            each message names the hyper-parameter.
    """

    _kind = float

    def __init__(self, hp_name, current_actual_value, obj_name, range_of_values=None,
                 type_of_mutation="perturbation", to_mutate=False, seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(hp_name=hp_name, current_actual_value=current_actual_value, obj_name=obj_name,
                         seeder=seeder, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type, to_mutate=to_mutate)
        if type_of_mutation not in _MUTATION_TYPES:
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'type_of_mutation' must be one of "
                                      f"{_MUTATION_TYPES}, got {type_of_mutation!r}.")
        self.type_of_mutation = type_of_mutation
        if range_of_values is not None:
            if len(range_of_values) != 2 or not all(_is_number(v) for v in range_of_values):
                raise HyperParameterError(f"HyperParameter '{hp_name}': 'range_of_values' must be [low, high] "
                                          f"of numbers, got {range_of_values!r}.")
            low, high = range_of_values
            if low > high:
                raise HyperParameterError(f"HyperParameter '{hp_name}': 'range_of_values' is reversed: "
                                          f"low {low} > high {high}.")
            range_of_values = [self._kind(low), self._kind(high)]
        elif to_mutate:
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'to_mutate' is True but no 'range_of_values'.")
        self.range_of_values = range_of_values
        self._validate_value()

    def _validate_value(self):
        v = self.current_actual_value
        if v is None:  # §22.1: a value can be anything; None means "unset" (SAC's target_entropy, n_steps...)
            return
        if not _is_number(v):
            raise HyperParameterError(f"HyperParameter '{self.hp_name}': value must be a number, got {v!r}.")
        if self._kind is int and float(v) != int(v):
            raise HyperParameterError(f"HyperParameter '{self.hp_name}': value must be an integer, got {v!r}.")
        self.current_actual_value = self._kind(v)
        if self.range_of_values is not None:
            low, high = self.range_of_values
            if not low <= self.current_actual_value <= high:
                raise HyperParameterError(f"HyperParameter '{self.hp_name}': value {v!r} lies outside "
                                          f"'range_of_values' [{low}, {high}].")

    def _mutation_bounds(self, first_mutation):
        low, high = self.range_of_values
        if self.type_of_mutation == "mutation" or first_mutation or self.current_actual_value is None:
            return low, high
        a, b = sorted((self.current_actual_value * 0.8, self.current_actual_value * 1.2))
        return max(a, low), min(b, high)


class Real(Numerical):
    """A continuous hyper-parameter; :meth:`mutate` draws from a continuous uniform distribution.

    Args:
        log (bool, False): beyond ARLO: Optuna samples it on a log scale (the range must be > 0).
    """

    _kind = float

    def __init__(self, hp_name, current_actual_value, obj_name, range_of_values=None,
                 type_of_mutation="perturbation", to_mutate=False, seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process", log=False):
        super().__init__(hp_name=hp_name, current_actual_value=current_actual_value, obj_name=obj_name,
                         range_of_values=range_of_values, type_of_mutation=type_of_mutation,
                         to_mutate=to_mutate, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        if log and (self.range_of_values is None or self.range_of_values[0] <= 0):
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'log' needs a range with low > 0.")
        self.log = bool(log)

    def mutate(self, first_mutation, rng=None):
        self._check_mutable()
        rng = self.local_prng if rng is None else rng
        low, high = self._mutation_bounds(first_mutation)
        self.current_actual_value = float(rng.uniform(low, high))

    def to_optuna_distribution(self):
        import optuna

        low, high = self.range_of_values
        return optuna.distributions.FloatDistribution(low, high, log=self.log)


class Integer(Numerical):
    """An integer hyper-parameter; :meth:`mutate` draws from a discrete uniform distribution
    (the perturbation bounds are made integers, as §22.4 says, rounding outward so that a small
    value can still change)."""

    _kind = int

    def mutate(self, first_mutation, rng=None):
        """Draw a new integer in place.

        A perturbation draws uniformly from ``[0.8 v, 1.2 v]`` with the bounds rounded *outward*
        (floor, ceil) and clipped to ``range_of_values``; when that window holds no integer but
        ``v`` (``v`` = 0, or a range of one value around it), it is widened by one on each side
        (still within the range), so a small value can move whenever the range allows it.
        (Rounding inward, as a plain cast to int of the bounds does, froze every value below 5.)
        """
        self._check_mutable()
        rng = self.local_prng if rng is None else rng
        low, high = self._mutation_bounds(first_mutation)
        r_low, r_high = (int(b) for b in self.range_of_values)
        low = max(int(np.floor(low + 1e-9)), r_low)
        high = min(int(np.ceil(high - 1e-9)), r_high)
        v = self.current_actual_value
        if v is not None and low >= high:  # only the current value: widen by one where the range allows
            low, high = max(min(low, v - 1), r_low), min(max(high, v + 1), r_high)
        if low > high:  # cannot happen for a value inside its range; keep the value
            return
        self.current_actual_value = int(rng.integers(low, high, endpoint=True))

    def to_optuna_distribution(self):
        import optuna

        low, high = self.range_of_values
        return optuna.distributions.IntDistribution(low, high)


_OPTUNA_PLAIN = (type(None), bool, int, float, str)


class Categorical(HyperParameter):
    """A categorical hyper-parameter; :meth:`mutate` draws uniformly from ``possible_values``.

    Values may be anything: numbers, strings, classes (networks, optimisers), functions, estimators.

    Args:
        possible_values (list, None): every value it may take; required when ``to_mutate`` is True.

    Raises:
        HyperParameterError: an empty list, or a value not in ``possible_values``.
    """

    def __init__(self, hp_name, current_actual_value, obj_name, possible_values=None, to_mutate=False,
                 seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process"):
        super().__init__(hp_name=hp_name, current_actual_value=current_actual_value, obj_name=obj_name,
                         seeder=seeder, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type, to_mutate=to_mutate)
        if possible_values is not None:
            possible_values = list(possible_values)
            if not possible_values:
                raise HyperParameterError(f"HyperParameter '{hp_name}': 'possible_values' is empty.")
        elif to_mutate:
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'to_mutate' is True but no 'possible_values'.")
        self.possible_values = possible_values
        self._validate_value()

    def index_of(self, value, same_type=False):
        """The index of ``value`` in ``possible_values``: the same object first, then an equal one
        (of the same type too when ``same_type``, so that ``1`` does not match ``True``); None if absent."""
        for i, candidate in enumerate(self.possible_values):
            if candidate is value:
                return i
        for i, candidate in enumerate(self.possible_values):
            try:
                if (not same_type or type(candidate) is type(value)) and bool(candidate == value):
                    return i
            except Exception:  # arrays, estimators: identity only
                continue
        return None

    def _validate_value(self):
        if self.possible_values is not None and self.index_of(self.current_actual_value) is None:
            raise HyperParameterError(f"HyperParameter '{self.hp_name}': value {self.current_actual_value!r} "
                                      f"is not in 'possible_values' {self.possible_values!r}.")

    def mutate(self, first_mutation, rng=None):
        self._check_mutable()
        rng = self.local_prng if rng is None else rng
        self.current_actual_value = self.possible_values[int(rng.integers(len(self.possible_values)))]

    def _plain(self):
        return all(isinstance(v, _OPTUNA_PLAIN) for v in self.possible_values)

    def to_optuna_distribution(self):
        """Plain values are Optuna's choices; other values (classes, ...) are chosen by index."""
        import optuna

        if self._plain():
            return optuna.distributions.CategoricalDistribution(list(self.possible_values))
        return optuna.distributions.CategoricalDistribution(list(range(len(self.possible_values))))

    def value_from_optuna(self, suggested):
        return suggested if self._plain() else self.possible_values[int(suggested)]


def _is_number(v):
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and np.isfinite(v)
