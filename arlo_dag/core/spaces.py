"""Helpers for MushroomRL's ``Box`` and ``Discrete`` spaces: plain descriptions and checks."""

import numpy as np
from mushroom_rl.utils.spaces import Box, Discrete

from arlo_dag.core.errors import ArloTypeError

__all__ = ["Box", "Discrete", "space_to_dict", "space_from_dict", "is_discrete", "check_space", "sample_box"]


def check_space(space, what):
    """Raise ArloTypeError unless ``space`` is a MushroomRL Box or Discrete."""
    if not isinstance(space, (Box, Discrete)):
        raise ArloTypeError(f"'{what}' must be a mushroom_rl Box or Discrete space, got {type(space).__name__}.")
    return space


def is_discrete(space):
    return isinstance(space, Discrete)


def space_to_dict(space):
    """A JSON-able description of a space (used in Parquet metadata and in cache keys)."""
    if isinstance(space, Discrete):
        return {"type": "Discrete", "n": int(space.n)}
    check_space(space, "space")
    return {"type": "Box", "low": np.asarray(space.low, dtype=float).tolist(),
            "high": np.asarray(space.high, dtype=float).tolist()}


def space_from_dict(d):
    if d["type"] == "Discrete":
        return Discrete(d["n"])
    return Box(np.asarray(d["low"], dtype=float), np.asarray(d["high"], dtype=float))


def sample_box(space, rng, cache, owner="space"):
    """One sample inside a Box drawn from ``rng``: uniform where both bounds are finite (as gym's
    ``Box.sample``), ``low + exponential`` / ``high - exponential`` where one is, normal where none is.

    Args:
        space (Box): the space.
        rng (numpy.random.Generator): the generator drawn from.
        cache (dict): a dict the caller keeps (``id(space) -> bounds``), so a space's bounds are
            broadcast once; up to 9 spaces are remembered.
        owner (str): named in the error.

    Raises:
        ArloTypeError: ``space`` is not a Box.
    """
    if not isinstance(space, Box):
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
