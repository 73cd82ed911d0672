"""The :class:`HyperParameter` base: validation of the common arguments, the randomness of
:meth:`~HyperParameter.mutate`, comparison and the JSON round trip (see :mod:`arlo_dag.units.hyperparameter`)."""

import copy
import json
import zlib
from typing import Any

import numpy as np

from arlo_dag.core.errors import HyperParameterError
from arlo_dag.core.unit import check_seed, check_unit_args
from arlo_dag.units.hp_values import NotJsonable, from_json_value, hash_part, same_value, to_json_value

__all__ = ["HyperParameter"]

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
        block_owner_flag (int, None): index of the owning block inside a pipeline.

    Raises:
        HyperParameterError: an empty or non-str ``hp_name``, a ``to_mutate`` that is not a bool.
        ArloTypeError / ArloValueError: a bad unit argument (``seeder`` < 0, ``verbosity`` 7, ...).
    """

    #: class name -> class, for :meth:`from_dict` (every subclass registers itself).
    _registry: dict[str, type["HyperParameter"]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        HyperParameter._registry[cls.__name__] = cls

    def __init__(self, hp_name: str, current_actual_value: Any, obj_name: str, seeder: int = 2,
                 log_mode: str = "console",
                 checkpoint_log_path: str | None = None, verbosity: int = 3, n_jobs: int = 1,
                 job_type: str = "process", to_mutate: bool = False) -> None:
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
    def set_local_prng(self, new_seeder: int) -> None:
        """The ARLO reference's reseeding of a unit: set ``seeder`` and restart the draws :meth:`mutate` makes
        without an ``rng`` (a hyper-parameter keeps no generator)."""
        self.seeder = check_seed(new_seeder, f"{self.obj_name}.seeder")
        self._n_draws = 0

    def update_verbosity(self, new_verbosity: int) -> None:
        """Accepted for ARLO scripts (every unit has it); a hyper-parameter does not log, so nothing changes."""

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

    def mutate(self, first_mutation: bool, rng: np.random.Generator | None = None) -> None:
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
    def to_optuna_distribution(self) -> Any:
        """The ``optuna.distributions`` object spanning this parameter's values."""
        raise NotImplementedError

    def value_from_optuna(self, suggested: Any) -> Any:
        """Map a value suggested by Optuna for :meth:`to_optuna_distribution` back to a value."""
        return suggested

    def with_value(self, value: Any) -> "HyperParameter":
        """Return a copy of this hyper-parameter whose ``current_actual_value`` is ``value``.

        Raises:
            HyperParameterError: ``value`` is not allowed (outside the range, not a possible value).
        """
        new = copy.copy(self)
        new.current_actual_value = value
        new._validate_value()
        return new

    def _validate_value(self) -> None:
        pass

    # -- definition, comparison ----------------------------------------------------------------------------
    def _definition(self):
        """The fields that define the search space (subclasses add theirs)."""
        return {"hp_name": self.hp_name, "to_mutate": self.to_mutate}

    def definition(self) -> tuple[Any, ...]:
        """The definition as a dict: ``hp_name``, ``to_mutate`` and the range / possible values,
        ``type_of_mutation``, ``log`` (what ``==`` compares, with the class and the value)."""
        return self._definition()

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if type(other) is not type(self):
            return NotImplemented
        mine, theirs = self._definition(), other._definition()
        return (mine.keys() == theirs.keys() and all(same_value(mine[k], theirs[k]) for k in mine)
                and same_value(self.current_actual_value, other.current_actual_value))

    def __hash__(self) -> int:
        return hash((type(self).__name__, *(hash_part(v) for v in self._definition().values())))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.hp_name}={self.current_actual_value!r}, to_mutate={self.to_mutate})"

    # -- JSON round trip -------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict of this hyper-parameter; :meth:`from_dict` rebuilds an equal one.

        What round-trips: the class, ``hp_name``, ``obj_name``, ``seeder``, ``to_mutate``, the range or
        ``possible_values``, ``type_of_mutation``, ``log``, ``block_owner_flag``, the draw count (so a
        rebuilt hyper-parameter continues the same draws) and the value.  Values (the current one and
        each possible one) may be None, bools, ints, floats (``inf``/``nan`` included), strs, and
        lists, tuples and str-keyed dicts of those (tuples stay tuples; numpy scalars come back as
        Python numbers, so a Categorical holding them compares unequal after the trip); and classes or functions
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
            return to_json_value(value)
        except NotJsonable as exc:
            raise HyperParameterError(f"HyperParameter '{self.hp_name}': '{what}' has no JSON form: {exc}. Only "
                                      "None, bools, numbers, strs, lists/tuples/str-keyed dicts of them, and classes "
                                      "or functions importable by name round-trip; pickle it instead.") from None

    @staticmethod
    def from_dict(data: Any) -> "HyperParameter":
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
            kwargs = {k: from_json_value(v) for k, v in data.items() if k not in known}
        except NotJsonable as exc:
            raise HyperParameterError(f"HyperParameter.from_dict: '{data['hp_name']}': {exc}.") from None
        try:
            hp = cls(**kwargs)
        except TypeError as exc:
            raise HyperParameterError(f"HyperParameter.from_dict: '{data['hp_name']}': {exc}.") from None
        hp.block_owner_flag = data.get("block_owner_flag")
        hp._n_draws = int(data.get("n_draws", 0))
        return hp

    def to_json(self, **json_kwargs: Any) -> str:
        """:meth:`to_dict` as JSON text (strict JSON: no NaN/Infinity literals); ``json_kwargs`` go to
        :func:`json.dumps` (``indent=2``...).  Raises HyperParameterError as :meth:`to_dict`."""
        return json.dumps(self.to_dict(), allow_nan=False, **json_kwargs)

    @staticmethod
    def from_json(text: str) -> "HyperParameter":
        """Rebuild a hyper-parameter from :meth:`to_json`'s text.  Raises HyperParameterError as
        :meth:`from_dict`, or on text that is not JSON."""
        try:
            data = json.loads(text)
        except (TypeError, ValueError) as exc:
            raise HyperParameterError(f"HyperParameter.from_json: not JSON text ({exc}).") from None
        return HyperParameter.from_dict(data)
