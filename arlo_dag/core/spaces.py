"""Helpers for MushroomRL's ``Box`` and ``Discrete`` spaces: plain descriptions and checks.

MushroomRL is imported only when a space is built (:func:`space_from_dict`, or the ``Box`` / ``Discrete``
names read from this module): ``import mushroom_rl.utils.spaces`` runs MushroomRL's package import, which
loads torch, scikit-learn, gymnasium, mujoco and OpenCV (~400 MiB per process). The checks need no import:
a value can only be an instance of MushroomRL's classes once their module is loaded, so while
``mushroom_rl.utils.spaces`` is absent from ``sys.modules`` nothing is a MushroomRL space, and once it is
there the checks are the same ``isinstance`` tests as before. A Dask worker that unpickles a trial (which
imports the engine and the tuners) so stays small unless a stage really uses MushroomRL.
"""

import importlib
import sys
import types
from collections.abc import Mapping, MutableMapping
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from arlo_dag.core.errors import ArloTypeError

if TYPE_CHECKING:  # at run time, read through __getattr__ below
    from mushroom_rl.utils.spaces import Box, Discrete

__all__ = ["Box", "Discrete", "make_box", "make_discrete", "space_to_dict", "space_from_dict", "is_discrete",
           "check_space", "sample_box"]

_SPACES_MODULE = "mushroom_rl.utils.spaces"
_S = TypeVar("_S")


def _loaded_spaces() -> types.ModuleType | None:
    """MushroomRL's spaces module if some code has imported it already, else None (nothing is a space)."""
    return sys.modules.get(_SPACES_MODULE)


def _spaces() -> types.ModuleType:
    """MushroomRL's spaces module, imported on first use (to build a space).

    Raises:
        ImportError: MushroomRL is not installed.
    """
    return _loaded_spaces() or importlib.import_module(_SPACES_MODULE)


def __getattr__(name: str) -> Any:
    """``Box`` and ``Discrete``: MushroomRL's classes, imported when first read (PEP 562).

    Args:
        name (str): the attribute asked for.

    Raises:
        AttributeError: for any other name.
    """
    if name in ("Box", "Discrete"):
        return getattr(_spaces(), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_box(low: Any, high: Any, shape: tuple[int, ...] | None = None) -> "Box":
    """MushroomRL's ``Box(low, high, shape)`` (imports MushroomRL).

    Args:
        low, high (float or array-like): the bounds.
        shape (tuple[int], None): the shape, when the bounds are scalars.
    """
    return _spaces().Box(low, high, shape)


def make_discrete(n: int) -> "Discrete":
    """MushroomRL's ``Discrete(n)`` (imports MushroomRL).

    Args:
        n (int): the number of values.
    """
    return _spaces().Discrete(n)


def _is_instance(space: object, *names: str) -> bool:
    module = _loaded_spaces()
    return module is not None and isinstance(space, tuple(getattr(module, n) for n in names))


def check_space(space: _S, what: str) -> _S:
    """Return ``space`` when it is a MushroomRL Box or Discrete.

    Args:
        space: the value to check.
        what (str): its name, named in the error.

    Raises:
        ArloTypeError: ``space`` is neither.
    """
    if not _is_instance(space, "Box", "Discrete"):
        raise ArloTypeError(f"'{what}' must be a mushroom_rl Box or Discrete space, got {type(space).__name__}.")
    return space


def is_discrete(space: object) -> bool:
    """Whether ``space`` is a MushroomRL ``Discrete`` space."""
    return _is_instance(space, "Discrete")


def space_to_dict(space: Any) -> dict[str, Any]:
    """A JSON-able description of a space (used in Parquet metadata and in cache keys).

    Args:
        space (Box or Discrete): the space.

    Raises:
        ArloTypeError: ``space`` is not a MushroomRL Box or Discrete.
    """
    if is_discrete(space):
        return {"type": "Discrete", "n": int(space.n)}
    check_space(space, "space")
    return {"type": "Box", "low": np.asarray(space.low, dtype=float).tolist(),
            "high": np.asarray(space.high, dtype=float).tolist()}


def space_from_dict(d: Mapping[str, Any]) -> "Box | Discrete":
    """The MushroomRL space :func:`space_to_dict` described (imports MushroomRL).

    Args:
        d (dict): what :func:`space_to_dict` returned.

    Raises:
        KeyError: ``d`` lacks one of the keys its ``'type'`` needs.
    """
    if d["type"] == "Discrete":
        return make_discrete(d["n"])
    return make_box(np.asarray(d["low"], dtype=float), np.asarray(d["high"], dtype=float))


def sample_box(space: Any, rng: np.random.Generator, cache: MutableMapping[int, Any],
               owner: str = "space") -> Any:
    """One sample inside a Box drawn from ``rng``: uniform where both bounds are finite (as gym's
    ``Box.sample``), ``low + exponential`` / ``high - exponential`` where one is, normal where none is.

    Args:
        space (Box): the space.
        rng (numpy.random.Generator): the generator drawn from.
        cache (dict): a dict the caller keeps (``id(space) -> bounds``), so a space's bounds are
            broadcast once; up to 9 spaces are remembered.
        owner (str, 'space'): named in the error.

    Returns:
        numpy.ndarray: the sample, of the space's shape.

    Raises:
        ArloTypeError: ``space`` is not a Box.
    """
    if not _is_instance(space, "Box"):
        raise ArloTypeError(f"{owner}: can only sample from a Box, got {type(space).__name__}.")
    cached = cache.get(id(space))
    if cached is None or cached[0] is not space:
        low, high = np.broadcast_to(space.low, space.shape), np.broadcast_to(space.high, space.shape)
        bounded = bool(np.all(np.isfinite(low)) and np.all(np.isfinite(high)))
        if len(cache) > 8:
            cache.clear()
        cached = cache[id(space)] = (space, low.astype(float), high.astype(float), bounded)
    if cached[3]:  # the usual case: every bound finite (same draws as the general path below)
        return rng.uniform(cached[1], cached[2])
    low, high = cached[1], cached[2]
    lo_b, hi_b = np.isfinite(low), np.isfinite(high)
    sample = np.empty(space.shape)
    both, none_ = lo_b & hi_b, ~lo_b & ~hi_b
    sample[both] = rng.uniform(low[both], high[both])
    sample[none_] = rng.normal(size=none_.sum())
    only_lo, only_hi = lo_b & ~hi_b, ~lo_b & hi_b
    sample[only_lo] = low[only_lo] + rng.exponential(size=only_lo.sum())
    sample[only_hi] = high[only_hi] - rng.exponential(size=only_hi.sum())
    return sample
