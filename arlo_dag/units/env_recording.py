"""How an environment's constructor call is recorded, so that it can be rebuilt as a recipe.

:func:`record_init_kwargs` binds a call to the class's ``__init__`` signature (defaults filled in,
arguments copied); :func:`generator_state` turns a numpy generator into the state that fixes its
draws (for fingerprints).  Used by :class:`~arlo_dag.units.env_spec.EnvSpec` and
:class:`~arlo_dag.units.env_base.BaseEnvironment`; knows neither.
"""

import copy
import inspect
from typing import Any

import numpy as np

from arlo_dag.core.session import current_session
from arlo_dag.core.unit import UNIT_DEFAULTS

__all__ = ["record_init_kwargs", "copy_argument", "generator_state"]

_SIGNATURES = current_session().memo("units.env_recording.signatures")  # a memo: never part of a cache key

#: The name of the ``**`` parameter that carries the unit arguments to AbstractUnit (see arlo_dag.core.unit):
#: their defaults are recorded like those of named parameters.
UNIT_ARGS_PARAMETER = "unit_args"


def _init_signature(cls):
    """``(signature of cls.__init__, name of self, names of **kwargs, has *args)``, cached per class."""
    found = _SIGNATURES.get(cls)
    if found is None or found[0] is not cls.__init__:
        sig = inspect.signature(cls.__init__)
        params = list(sig.parameters.values())
        var_kw = tuple(p.name for p in params if p.kind is inspect.Parameter.VAR_KEYWORD)
        var_pos = any(p.kind is inspect.Parameter.VAR_POSITIONAL for p in params)
        found = (cls.__init__, sig, params[0].name if params else None, var_kw, var_pos)
        _SIGNATURES[cls] = found
    return found[1:]


def record_init_kwargs(cls, args: tuple[Any, ...], kwargs: dict[str, Any],
                       uncopied: tuple[type, ...] = ()) -> dict[str, Any] | None:
    """The keyword arguments ``cls(*args, **kwargs)`` is built with, defaults included (None: not possible).

    Defaults are recorded so that two environments built the same way, one spelling a default out,
    have the same spec and fingerprint; a ``**unit_args`` parameter records the unit arguments'
    defaults (:data:`~arlo_dag.core.unit.UNIT_DEFAULTS`) too.  Arguments are copied
    (:func:`copy_argument`), except instances of the types in ``uncopied`` (environments, specs).
    """
    try:
        sig, self_name, var_kw, var_pos = _init_signature(cls)
        if var_pos:
            return None  # *args: cannot be rebuilt by keyword
        bound = sig.bind(None, *args, **kwargs)
        bound.apply_defaults()
        init_kwargs = dict(bound.arguments)
        init_kwargs.pop(self_name, None)
        for name in var_kw:
            extra = init_kwargs.pop(name, {})
            if name == UNIT_ARGS_PARAMETER:
                extra = {**UNIT_DEFAULTS, **extra}
            init_kwargs.update(extra)
    except (TypeError, ValueError):
        return None
    return {k: copy_argument(v, uncopied) for k, v in init_kwargs.items()}


def copy_argument(value: Any, uncopied: tuple[type, ...] = ()) -> Any:
    """A private copy of a constructor argument (instances of ``uncopied`` and plain scalars are kept
    as they are), so a caller mutating the array it passed does not change the recipe."""
    if value is None or isinstance(value, (bool, int, float, str)) or (uncopied and isinstance(value, uncopied)):
        return value
    try:
        return copy.deepcopy(value)
    except Exception:  # noqa: BLE001 - an argument that cannot be copied is recorded as it is
        return value


def generator_state(value: Any) -> Any:
    """A numpy generator as the state that determines its draws (other values unchanged)."""
    if isinstance(value, np.random.Generator):
        return {"numpy.random.Generator": type(value.bit_generator).__name__, "state": value.bit_generator.state}
    if isinstance(value, np.random.RandomState):
        return {"numpy.random.RandomState": value.get_state(legacy=False)}
    return value
