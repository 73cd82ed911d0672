"""Hyper-parameters, as in the ARLO reference: :class:`Real`, :class:`Integer`, :class:`Categorical`.

They are light value objects in the spirit of Optuna's distributions:

- **validated** when made (a bad range, a value outside it, an unknown ``type_of_mutation`` raise
  :class:`~arlo_dag.core.errors.HyperParameterError` naming the hyper-parameter and the argument);
- **comparable**: ``==`` compares the *definition* (class, ``hp_name``, range or possible values,
  ``to_mutate``, ``type_of_mutation``, ``log``) and the current value; labels (``obj_name``), the
  seeder and the draw count are not compared.  ``hash()`` covers the definition only, so a hyper-parameter
  keeps its hash when :meth:`~HyperParameter.mutate` changes its value;
- **a JSON round trip**: :meth:`~HyperParameter.to_dict` / :meth:`~HyperParameter.from_dict` and
  :meth:`~HyperParameter.to_json` / :meth:`~HyperParameter.from_json` (see ``to_dict`` for what
  round-trips: plain values, tuples, classes and functions importable by name; an object such as a
  policy instance raises instead of being written half-way);
- **no Logger and no PRNG of their own**.  ``mutate(first_mutation, rng=None)`` draws from ``rng`` (a
  numpy ``Generator`` or an int seed) when given (the genetic tuner passes its own generator); without
  it the draw comes from a generator made for that one draw from ``(seeder, hp_name, draw count)``:
  reproducible, independent between hyper-parameters, and nothing but an int is kept.

The reference's mutable ``current_actual_value`` and in-place ``mutate()`` are kept, as are the
constructor arguments of :class:`~arlo_dag.core.unit.AbstractUnit` (``obj_name``, ``seeder``,
``log_mode``, ``checkpoint_log_path``, ``verbosity``, ``n_jobs``, ``job_type``): they are validated
(:func:`~arlo_dag.core.unit.check_unit_args`); ``obj_name`` and ``seeder`` are kept, the logging and
parallel settings are accepted for ARLO scripts and dropped (a hyper-parameter neither logs nor runs
jobs).  Both tuners read the same objects: the genetic tuner calls :meth:`HyperParameter.mutate`, the
Optuna tuner reads :meth:`HyperParameter.to_optuna_distribution`.

The base class is in :mod:`arlo_dag.units.hp_base`, value comparison and JSON forms in
:mod:`arlo_dag.units.hp_values`; this module holds the concrete kinds and re-exports the base.
"""

from collections.abc import Sequence
from typing import Any

import numpy as np

from arlo_dag.core.errors import HyperParameterError
from arlo_dag.units.hp_base import HyperParameter
from arlo_dag.units.hp_values import PLAIN_TYPES, is_number

__all__ = ["HyperParameter", "Numerical", "Real", "Integer", "Categorical"]

_MUTATION_TYPES = ("perturbation", "mutation")


class Numerical(HyperParameter):
    """Base of numeric hyper-parameters.

    Args:
        range_of_values (list, None): ``[low, high]``; required when ``to_mutate`` is True.
        type_of_mutation (str, 'perturbation'): 'perturbation' (after the first mutation, new values
            are drawn in ``value * [0.8, 1.2]`` clipped to the range) or 'mutation' (always the whole
            range).
        (and the :class:`HyperParameter` arguments; ``log_mode``, ``checkpoint_log_path``,
        ``verbosity``, ``n_jobs``, ``job_type`` by keyword, as ``**unit_args``)

    ``current_actual_value`` is a number, or None (the ARLO reference: "it can be anything"; blocks read None
    as "unset", e.g. SAC's ``target_entropy`` or an unused ``n_steps``).  A mutation of a None
    value draws from the whole ``range_of_values``.

    Raises:
        HyperParameterError: a range that is not two numbers, a reversed range, a value (other than
            None) that is not a number or lies outside the range, an unknown ``type_of_mutation``;
            each message names the hyper-parameter.
    """

    _kind: type[Any] = float
    #: ``[low, high]`` (of ``_kind``), or None: the mutation paths run only with one set
    range_of_values: Any

    def __init__(self, hp_name: str, current_actual_value: Any, obj_name: str,
                 range_of_values: Sequence[float] | None = None,
                 type_of_mutation: str = "perturbation", to_mutate: bool = False, seeder: int = 2,
                 **unit_args: Any) -> None:
        super().__init__(hp_name, current_actual_value, obj_name, seeder=seeder, to_mutate=to_mutate, **unit_args)
        if type_of_mutation not in _MUTATION_TYPES:
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'type_of_mutation' must be one of "
                                      f"{_MUTATION_TYPES}, got {type_of_mutation!r}.")
        self.type_of_mutation = type_of_mutation
        if range_of_values is not None:
            if (isinstance(range_of_values, (str, bytes)) or not hasattr(range_of_values, "__len__")
                    or len(range_of_values) != 2 or not all(is_number(v) for v in range_of_values)):
                raise HyperParameterError(f"HyperParameter '{hp_name}': 'range_of_values' must be [low, high] "
                                          f"of numbers, got {range_of_values!r}.")
            low, high = range_of_values
            if low > high:
                raise HyperParameterError(f"HyperParameter '{hp_name}': 'range_of_values' is reversed: "
                                          f"low {low} > high {high}.")
            if self._kind is int and (float(low) != int(low) or float(high) != int(high)):
                raise HyperParameterError(f"HyperParameter '{hp_name}': 'range_of_values' of an Integer must hold "
                                          f"integers, got {range_of_values!r}.")
            range_of_values = [self._kind(low), self._kind(high)]
        elif to_mutate:
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'to_mutate' is True but no 'range_of_values'.")
        self.range_of_values = range_of_values
        self._validate_value()

    def _definition(self):
        return {**super()._definition(), "range_of_values": self.range_of_values,
                "type_of_mutation": self.type_of_mutation}

    def _validate_value(self):
        v = self.current_actual_value
        if v is None:  # the ARLO reference: a value can be anything; None means "unset" (SAC's target_entropy...)
            return
        if not is_number(v):
            raise HyperParameterError(f"HyperParameter '{self.hp_name}': value must be a finite number, got {v!r}.")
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
        (and the :class:`Numerical` arguments)

    Raises:
        HyperParameterError: as :class:`Numerical`; ``log`` not a bool, or ``log`` without a range > 0.
    """

    _kind: type[Any] = float

    def __init__(self, hp_name: str, current_actual_value: Any, obj_name: str,
                 range_of_values: Sequence[float] | None = None,
                 type_of_mutation: str = "perturbation", to_mutate: bool = False, seeder: int = 2, log: bool = False,
                 **unit_args: Any) -> None:
        super().__init__(hp_name, current_actual_value, obj_name, range_of_values, type_of_mutation, to_mutate,
                         seeder, **unit_args)
        if not isinstance(log, (bool, np.bool_)):
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'log' must be a bool, got {log!r}.")
        if log and (self.range_of_values is None or self.range_of_values[0] <= 0):
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'log' needs a range with low > 0.")
        self.log = bool(log)

    def _definition(self):
        return {**super()._definition(), "log": self.log}

    def mutate(self, first_mutation: bool, rng: np.random.Generator | None = None) -> None:
        """Draw a new float uniformly in the range, or in ``value * [0.8, 1.2]`` clipped to it (see
        :class:`Numerical`).  ``rng``: see :meth:`HyperParameter.mutate`."""
        self._check_mutable()
        low, high = self._mutation_bounds(first_mutation)
        self.current_actual_value = float(self._generator(rng).uniform(low, high))

    def to_optuna_distribution(self) -> Any:
        import optuna

        low, high = self.range_of_values
        return optuna.distributions.FloatDistribution(low, high, log=self.log)


class Integer(Numerical):
    """An integer hyper-parameter; :meth:`mutate` draws from a discrete uniform distribution
    (the perturbation bounds are made integers, as the ARLO reference says, rounding outward so that a small
    value can still change)."""

    _kind: type[Any] = int

    def mutate(self, first_mutation: bool, rng: np.random.Generator | None = None) -> None:
        """Draw a new integer in place.  ``rng``: see :meth:`HyperParameter.mutate`.

        A perturbation draws uniformly from ``[0.8 v, 1.2 v]`` with the bounds rounded *outward*
        (floor, ceil) and clipped to ``range_of_values``; when that window holds no integer but
        ``v`` (``v`` = 0, or a range of one value around it), it is widened by one on each side
        (still within the range), so a small value can move whenever the range allows it.
        (Rounding inward, as a plain cast to int of the bounds does, froze every value below 5.)
        """
        self._check_mutable()
        low, high = self._mutation_bounds(first_mutation)
        r_low, r_high = (int(b) for b in self.range_of_values)
        low = max(int(np.floor(low + 1e-9)), r_low)
        high = min(int(np.ceil(high - 1e-9)), r_high)
        v = self.current_actual_value
        if v is not None and low >= high:  # only the current value: widen by one where the range allows
            low, high = max(min(low, v - 1), r_low), min(max(high, v + 1), r_high)
        if low > high:  # cannot happen for a value inside its range; keep the value
            return
        self.current_actual_value = int(self._generator(rng).integers(low, high, endpoint=True))

    def to_optuna_distribution(self) -> Any:
        import optuna

        low, high = self.range_of_values
        return optuna.distributions.IntDistribution(low, high)


class Categorical(HyperParameter):
    """A categorical hyper-parameter; :meth:`mutate` draws uniformly from ``possible_values``.

    Values may be anything: numbers, strings, classes (networks, optimisers), functions, estimators
    (but only some have a JSON form: see :meth:`HyperParameter.to_dict`).

    Args:
        possible_values (list, None): every value it may take; required when ``to_mutate`` is True.
        (and the :class:`HyperParameter` arguments; the unit arguments after ``seeder`` by keyword)

    Raises:
        HyperParameterError: an empty list, or a value not in ``possible_values``.
    """

    #: the list of possible values, or None: the mutation paths run only with one set
    possible_values: Any

    def __init__(self, hp_name: str, current_actual_value: Any, obj_name: str,
                 possible_values: Sequence[Any] | None = None, to_mutate: bool = False,
                 seeder: int = 2, **unit_args: Any) -> None:
        super().__init__(hp_name, current_actual_value, obj_name, seeder=seeder, to_mutate=to_mutate, **unit_args)
        if possible_values is not None:
            if isinstance(possible_values, (str, bytes, dict)) or not hasattr(possible_values, "__iter__"):
                raise HyperParameterError(f"HyperParameter '{hp_name}': 'possible_values' must be a list, got "
                                          f"{type(possible_values).__name__}.")
            possible_values = list(possible_values)
            if not possible_values:
                raise HyperParameterError(f"HyperParameter '{hp_name}': 'possible_values' is empty.")
        elif to_mutate:
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'to_mutate' is True but no 'possible_values'.")
        self.possible_values = possible_values
        self._validate_value()

    def _definition(self):
        return {**super()._definition(), "possible_values": self.possible_values}

    def index_of(self, value: Any, same_type: bool = False) -> int | None:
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

    def mutate(self, first_mutation: bool, rng: np.random.Generator | None = None) -> None:
        """Draw a possible value uniformly (``first_mutation`` is not used: the ARLO reference draws a
        categorical uniformly every time).  ``rng``: see
        :meth:`HyperParameter.mutate`."""
        self._check_mutable()
        self.current_actual_value = self.possible_values[int(self._generator(rng).integers(len(self.possible_values)))]

    def _plain(self):
        return all(isinstance(v, PLAIN_TYPES) for v in self.possible_values)

    def to_optuna_distribution(self) -> Any:
        """Plain values are Optuna's choices; other values (classes, ...) are chosen by index."""
        import optuna

        if self._plain():
            return optuna.distributions.CategoricalDistribution(list(self.possible_values))
        return optuna.distributions.CategoricalDistribution(list(range(len(self.possible_values))))

    def value_from_optuna(self, suggested: Any) -> Any:
        return suggested if self._plain() else self.possible_values[int(suggested)]
