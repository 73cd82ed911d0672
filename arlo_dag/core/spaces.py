"""Helpers for MushroomRL's ``Box`` and ``Discrete`` spaces: plain descriptions and checks."""

import numpy as np
from mushroom_rl.utils.spaces import Box, Discrete

from arlo_dag.core.errors import ArloTypeError

__all__ = ["Box", "Discrete", "space_to_dict", "space_from_dict", "is_discrete", "check_space"]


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
