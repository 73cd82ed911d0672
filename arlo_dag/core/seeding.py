"""Seeds: independent child seeds spawned from one seed (NumPy's ``SeedSequence``)."""

import numpy as np

__all__ = ["spawn_seeds"]


def spawn_seeds(seed, n):
    """``n`` independent 32-bit seeds derived from ``seed`` (the same ``seed`` gives the same list).

    Args:
        seed (int or sequence of int): the parent seed.
        n (int): how many child seeds.
    """
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(int(n))]
