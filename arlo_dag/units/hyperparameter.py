"""Hyper-parameters (§22): :class:`Real`, :class:`Integer`, :class:`Categorical`.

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
"""

import copy
import importlib
import json
import math
import zlib

import numpy as np

from arlo_dag.core.errors import HyperParameterError
from arlo_dag.core.unit import check_seed, check_unit_args

__all__ = ["HyperParameter", "Numerical", "Real", "Integer", "Categorical"]

_MUTATION_TYPES = ("perturbation", "mutation")
_JSON_FORMAT = 1


class HyperParameter:
    """Base of all hyper-parameters.

    Args:
        hp_name (str): the exact name of the parameter in the block that uses it.
        current_actual_value (object): its current value.
        obj_name (str): name of this object (a label).
        seeder (int, 2): seed of the draws :meth:`mutate` makes when it is given no ``rng``.
        log_mode, checkpoint_log_path, verbosity, n_jobs, job_type: the
            :class:`~arlo_dag.core.unit.AbstractUnit` arguments, validated and not kept.
        to_mutate (bool, False): True if tuners may change it.

    Members:
        block_owner_flag (int, None): index of the owning block inside a pipeline (§6).

    Raises:
        HyperParameterError: an empty or non-str ``hp_name``, a ``to_mutate`` that is not a bool.
        ArloTypeError / ArloValueError: a bad unit argument (``seeder`` < 0, ``verbosity`` 7, ...).
    """

    #: class name -> class, for :meth:`from_dict` (every subclass registers itself).
    _registry = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        HyperParameter._registry[cls.__name__] = cls

    def __init__(self, hp_name, current_actual_value, obj_name, seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process", to_mutate=False):
        args = check_unit_args(obj_name, seeder=seeder, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                               verbosity=verbosity, n_jobs=n_jobs, job_type=job_type, owner=type(self).__name__)
        if not isinstance(hp_name, str) or not hp_name:
            raise HyperParameterError(f"HyperParameter '{obj_name}': 'hp_name' must be a non-empty str, "
                                      f"got {hp_name!r}.")
        if not isinstance(to_mutate, bool):
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'to_mutate' must be a bool, got {to_mutate!r}.")
        self.hp_name = hp_name
        self.obj_name = obj_name
        self.seeder = args["seeder"]
        self.current_actual_value = current_actual_value
        self.to_mutate = to_mutate
        self.block_owner_flag = None
        self._n_draws = 0  # draws made without an rng: the only randomness state (an int)

    # -- randomness ---------------------------------------------------------------------------------------
    def set_local_prng(self, new_seeder):
        """The reference's reseeding (§4.1): set ``seeder`` and restart the draws :meth:`mutate` makes
        without an ``rng`` (a hyper-parameter keeps no generator)."""
        self.seeder = check_seed(new_seeder, f"{self.obj_name}.seeder")
        self._n_draws = 0

    def update_verbosity(self, new_verbosity):
        """Accepted for ARLO scripts (§4.1); a hyper-parameter does not log, so nothing changes."""

    def _generator(self, rng):
        """The generator one mutation draws from: ``rng`` itself, a fresh one from an int ``rng``, or
        (``rng`` None) one made from ``(seeder, crc32(hp_name), number of such draws so far)``."""
        if isinstance(rng, np.random.Generator):
            return rng
        if rng is not None:
            return np.random.default_rng(check_seed(rng, f"HyperParameter '{self.hp_name}': 'rng'"))
        gen = np.random.default_rng([self.seeder, zlib.crc32(self.hp_name.encode()), self._n_draws])
        self._n_draws += 1
        return gen

    def _check_mutable(self):
        if not self.to_mutate:
            raise HyperParameterError(f"HyperParameter '{self.hp_name}' has 'to_mutate' False: it cannot be mutated.")

    def mutate(self, first_mutation, rng=None):
        """Draw a new ``current_actual_value`` in place (see subclasses).

        Args:
            first_mutation (bool): True the first time the parameter is mutated.
            rng (numpy.random.Generator or int, None): what to draw from: a generator (used as it is),
                an int seed, or None: a draw derived from ``seeder``, ``hp_name`` and how many such
                draws this hyper-parameter made (so repeated calls differ, and the same sequence of
                calls gives the same values).

        Raises:
            HyperParameterError: when ``to_mutate`` is False.
        """
        raise NotImplementedError

    # -- tuners ----------------------------------------------------------------------------------------------
    def to_optuna_distribution(self):
        """The ``optuna.distributions`` object spanning this parameter's values."""
        raise NotImplementedError

    def value_from_optuna(self, suggested):
        """Map a value suggested by Optuna for :meth:`to_optuna_distribution` back to a value."""
        return suggested

    def with_value(self, value):
        """Return a copy of this hyper-parameter whose ``current_actual_value`` is ``value``.

        Raises:
            HyperParameterError: ``value`` is not allowed (outside the range, not a possible value).
        """
        new = copy.copy(self)
        new.current_actual_value = value
        new._validate_value()
        return new

    def _validate_value(self):
        pass

    # -- definition, comparison ----------------------------------------------------------------------------
    def _definition(self):
        """The fields that define the search space (subclasses add theirs)."""
        return {"hp_name": self.hp_name, "to_mutate": self.to_mutate}

    def definition(self):
        """The definition as a dict: ``hp_name``, ``to_mutate`` and the range / possible values,
        ``type_of_mutation``, ``log`` (what ``==`` compares, with the class and the value)."""
        return self._definition()

    def _same_value(self, a, b):
        return _same(a, b)

    def __eq__(self, other):
        if self is other:
            return True
        if type(other) is not type(self):
            return NotImplemented
        mine, theirs = self._definition(), other._definition()
        return (mine.keys() == theirs.keys() and all(_same(mine[k], theirs[k]) for k in mine)
                and self._same_value(self.current_actual_value, other.current_actual_value))

    def __hash__(self):
        return hash((type(self).__name__, *(_hash_part(v) for v in self._definition().values())))

    def __repr__(self):
        return f"{type(self).__name__}({self.hp_name}={self.current_actual_value!r}, to_mutate={self.to_mutate})"

    # -- JSON round trip -------------------------------------------------------------------------------------
    def to_dict(self):
        """A JSON-able dict of this hyper-parameter; :meth:`from_dict` rebuilds an equal one.

        What round-trips: the class, ``hp_name``, ``obj_name``, ``seeder``, ``to_mutate``, the range or
        ``possible_values``, ``type_of_mutation``, ``log``, ``block_owner_flag``, the draw count (so a
        rebuilt hyper-parameter continues the same draws) and the value.  Values (the current one and
        each possible one) may be None, bools, ints, floats (``inf``/``nan`` included), strs, and
        lists, tuples and str-keyed dicts of those (tuples stay tuples); and classes or functions
        importable by their module and qualified name (``ExtraTreesRegressor``, ``torch.optim.Adam``,
        ``EpsGreedy``), written as ``{"__import__": "module:qualname"}`` and imported again on the way
        back.  The logging and parallel arguments are not written (a hyper-parameter does not keep them).

        Raises:
            HyperParameterError: a value that is none of those (an object such as a policy or a fitted
                estimator, a lambda, a local class, an array); the message names the hyper-parameter
                and the value.  Such hyper-parameters are picklable, but have no JSON form.
        """
        out = {"format": _JSON_FORMAT, "type": type(self).__name__, "hp_name": self.hp_name,
               "obj_name": self.obj_name, "seeder": self.seeder, "to_mutate": self.to_mutate}
        for key, value in self._definition().items():
            if key not in out:
                out[key] = self._encode(value, key)
        out["current_actual_value"] = self._encode(self.current_actual_value, "current_actual_value")
        if self.block_owner_flag is not None:
            out["block_owner_flag"] = self.block_owner_flag
        if self._n_draws:
            out["n_draws"] = self._n_draws
        return out

    def _encode(self, value, what):
        try:
            return _to_json_value(value)
        except _NotJsonable as exc:
            raise HyperParameterError(f"HyperParameter '{self.hp_name}': '{what}' has no JSON form: {exc}. Only "
                                      "None, bools, numbers, strs, lists/tuples/str-keyed dicts of them, and classes "
                                      "or functions importable by name round-trip; pickle it instead.") from None

    @staticmethod
    def from_dict(data):
        """Rebuild a hyper-parameter from :meth:`to_dict`'s output (validated as when made).

        Raises:
            HyperParameterError: not such a dict, an unknown ``type`` or format, a class or function that
                cannot be imported, or values the constructor refuses.
        """
        if not isinstance(data, dict) or "type" not in data or "hp_name" not in data:
            raise HyperParameterError(f"HyperParameter.from_dict: expected the dict of to_dict(), got {data!r:.80}.")
        if data.get("format", _JSON_FORMAT) != _JSON_FORMAT:
            raise HyperParameterError(f"HyperParameter.from_dict: unknown format {data.get('format')!r}.")
        cls = HyperParameter._registry.get(data["type"])
        if cls is None:
            raise HyperParameterError(f"HyperParameter.from_dict: unknown type {data['type']!r}; known: "
                                      f"{sorted(HyperParameter._registry)}.")
        known = {"format", "type", "block_owner_flag", "n_draws"}
        try:
            kwargs = {k: _from_json_value(v) for k, v in data.items() if k not in known}
        except _NotJsonable as exc:
            raise HyperParameterError(f"HyperParameter.from_dict: '{data['hp_name']}': {exc}.") from None
        try:
            hp = cls(**kwargs)
        except TypeError as exc:
            raise HyperParameterError(f"HyperParameter.from_dict: '{data['hp_name']}': {exc}.") from None
        hp.block_owner_flag = data.get("block_owner_flag")
        hp._n_draws = int(data.get("n_draws", 0))
        return hp

    def to_json(self, **json_kwargs):
        """:meth:`to_dict` as JSON text (strict JSON: no NaN/Infinity literals); ``json_kwargs`` go to
        :func:`json.dumps` (``indent=2``...).  Raises HyperParameterError as :meth:`to_dict`."""
        return json.dumps(self.to_dict(), allow_nan=False, **json_kwargs)

    @staticmethod
    def from_json(text):
        """Rebuild a hyper-parameter from :meth:`to_json`'s text.  Raises HyperParameterError as
        :meth:`from_dict`, or on text that is not JSON."""
        try:
            data = json.loads(text)
        except (TypeError, ValueError) as exc:
            raise HyperParameterError(f"HyperParameter.from_json: not JSON text ({exc}).") from None
        return HyperParameter.from_dict(data)


class Numerical(HyperParameter):
    """Base of numeric hyper-parameters.

    Args:
        range_of_values (list, None): ``[low, high]``; required when ``to_mutate`` is True.
        type_of_mutation (str, 'perturbation'): 'perturbation' (after the first mutation, new values
            are drawn in ``value * [0.8, 1.2]`` clipped to the range) or 'mutation' (always the whole
            range).
        (and the :class:`HyperParameter` arguments; ``log_mode``, ``checkpoint_log_path``,
        ``verbosity``, ``n_jobs``, ``job_type`` by keyword, as ``**unit_args``)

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
                 type_of_mutation="perturbation", to_mutate=False, seeder=2, **unit_args):
        super().__init__(hp_name, current_actual_value, obj_name, seeder=seeder, to_mutate=to_mutate, **unit_args)
        if type_of_mutation not in _MUTATION_TYPES:
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'type_of_mutation' must be one of "
                                      f"{_MUTATION_TYPES}, got {type_of_mutation!r}.")
        self.type_of_mutation = type_of_mutation
        if range_of_values is not None:
            if (isinstance(range_of_values, (str, bytes)) or not hasattr(range_of_values, "__len__")
                    or len(range_of_values) != 2 or not all(_is_number(v) for v in range_of_values)):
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
        if v is None:  # §22.1: a value can be anything; None means "unset" (SAC's target_entropy, n_steps...)
            return
        if not _is_number(v):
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

    _kind = float

    def __init__(self, hp_name, current_actual_value, obj_name, range_of_values=None,
                 type_of_mutation="perturbation", to_mutate=False, seeder=2, log=False, **unit_args):
        super().__init__(hp_name, current_actual_value, obj_name, range_of_values, type_of_mutation, to_mutate,
                         seeder, **unit_args)
        if not isinstance(log, (bool, np.bool_)):
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'log' must be a bool, got {log!r}.")
        if log and (self.range_of_values is None or self.range_of_values[0] <= 0):
            raise HyperParameterError(f"HyperParameter '{hp_name}': 'log' needs a range with low > 0.")
        self.log = bool(log)

    def _definition(self):
        return {**super()._definition(), "log": self.log}

    def mutate(self, first_mutation, rng=None):
        """Draw a new float uniformly in the range, or in ``value * [0.8, 1.2]`` clipped to it (see
        :class:`Numerical`).  ``rng``: see :meth:`HyperParameter.mutate`."""
        self._check_mutable()
        low, high = self._mutation_bounds(first_mutation)
        self.current_actual_value = float(self._generator(rng).uniform(low, high))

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

    def to_optuna_distribution(self):
        import optuna

        low, high = self.range_of_values
        return optuna.distributions.IntDistribution(low, high)


_OPTUNA_PLAIN = (type(None), bool, int, float, str)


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

    def __init__(self, hp_name, current_actual_value, obj_name, possible_values=None, to_mutate=False,
                 seeder=2, **unit_args):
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
        """Draw a possible value uniformly (``first_mutation`` is not used: §22.5).  ``rng``: see
        :meth:`HyperParameter.mutate`."""
        self._check_mutable()
        self.current_actual_value = self.possible_values[int(self._generator(rng).integers(len(self.possible_values)))]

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


# -- helpers ----------------------------------------------------------------------------------------------
def _is_number(v):
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and np.isfinite(v)


def _same(a, b):
    """``a`` and ``b`` are the same value: the same object, or of the same type and equal (lists and
    tuples element by element; values whose ``==`` fails or is not a bool, such as arrays, only when
    they are the same object)."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float) and math.isnan(a) and math.isnan(b):
        return True
    try:
        eq = a == b
    except Exception:  # noqa: BLE001 - an object whose == fails: identity only
        return False
    return eq if isinstance(eq, bool) else False


def _hash_part(value):
    """A hashable stand-in of a definition field (lists by length and their plain elements)."""
    if isinstance(value, list):
        return ("list", len(value), tuple(v for v in value if isinstance(v, _OPTUNA_PLAIN)))
    return value if isinstance(value, _OPTUNA_PLAIN) else type(value).__name__


class _NotJsonable(Exception):
    pass


_TAGS = ("__import__", "__tuple__", "__float__", "__dict__")


def _to_json_value(value):
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else {"__float__": repr(f)}
    if isinstance(value, list):
        return [_to_json_value(v) for v in value]
    if isinstance(value, tuple) and type(value) is tuple:
        return {"__tuple__": [_to_json_value(v) for v in value]}
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise _NotJsonable(f"a dict with keys that are not str ({value!r:.60})")
        out = {k: _to_json_value(v) for k, v in value.items()}
        return {"__dict__": out} if len(out) == 1 and next(iter(out)) in _TAGS else out
    if isinstance(value, type) or callable(value) and hasattr(value, "__qualname__") and hasattr(value, "__module__"):
        return {"__import__": _import_path(value)}
    raise _NotJsonable(f"{value!r:.60} is a {type(value).__qualname__} object")


def _import_path(obj):
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if not module or not qualname or "<" in qualname or module == "__main__":
        raise _NotJsonable(f"{obj!r:.60} cannot be imported by name (module {module!r}, name {qualname!r})")
    try:
        found = _import_object(module, qualname)
    except _NotJsonable:
        found = None
    if found is not obj:
        raise _NotJsonable(f"{obj!r:.60} is not what {module}:{qualname} imports")
    return f"{module}:{qualname}"


def _import_object(module, qualname):
    try:
        found = importlib.import_module(module)
        for part in qualname.split("."):
            found = getattr(found, part)
    except (ImportError, AttributeError) as exc:
        raise _NotJsonable(f"cannot import {module}:{qualname} ({exc})") from None
    return found


def _from_json_value(value):
    if isinstance(value, list):
        return [_from_json_value(v) for v in value]
    if isinstance(value, dict):
        if len(value) == 1:
            (tag, inner), = value.items()
            if tag == "__import__":
                return _import_object(*inner.split(":", 1))
            if tag == "__tuple__":
                return tuple(_from_json_value(v) for v in inner)
            if tag == "__float__":
                return float(inner)
            if tag == "__dict__":
                return {k: _from_json_value(v) for k, v in inner.items()}
        return {k: _from_json_value(v) for k, v in value.items()}
    return value
