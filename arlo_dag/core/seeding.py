"""Seeds: independent child seeds spawned from one seed (NumPy's ``SeedSequence``)."""

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

__all__ = ["spawn_seeds", "seeded_global_generators"]


def spawn_seeds(seed: int | Sequence[int], n: int) -> list[int]:
    """``n`` independent 32-bit seeds derived from ``seed`` (the same ``seed`` gives the same list).

    Args:
        seed (int or sequence of int): the parent seed.
        n (int): how many child seeds.

    Returns:
        list[int]: the ``n`` child seeds, each in 0..2**32-1.

    Raises:
        ValueError / TypeError: from NumPy, for a negative or non-integer ``seed``.
    """
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(int(n))]


class seeded_global_generators:  # noqa: N801 - used like a function: ``with seeded_global_generators(seed):``
    """Seed Python's ``random``, NumPy's global generator and, when it is imported, torch's from ``seed``
    for the duration of a ``with`` block, then put back the states they had.

    A stage that draws from a global generator (a MushroomRL policy drawing from ``np.random``, a
    user's ``random.random()``) then gives what its seed determines, whoever ran before it and
    whatever the pipeline file seeded: its output is a function of its cache key, and code after the
    stage sees the same global states whether the stage ran or was a cache hit.

    Args:
        seed (int, None): the stage's seed (reduced modulo 2**32); None leaves the generators as they are.

    Raises:
        TypeError / ValueError: ``seed`` cannot be read as an int.
    """

    def __init__(self, seed: int | None) -> None:
        self.seed = None if seed is None else int(seed) % 2**32
        self._saved: tuple[Any, Any, Any] | None = None

    def __enter__(self) -> "seeded_global_generators":
        if self.seed is None:
            return self
        import random
        import sys

        torch = sys.modules.get("torch")
        self._saved = (random.getstate(), np.random.get_state(),
                       torch.random.get_rng_state() if torch is not None else None)
        random.seed(self.seed)
        np.random.seed(self.seed)
        if torch is not None:
            torch.random.manual_seed(self.seed)
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        if self._saved is not None:
            import random
            import sys

            py_state, np_state, torch_state = self._saved
            random.setstate(py_state)
            np.random.set_state(np_state)
            torch = sys.modules.get("torch")
            if torch is not None and torch_state is not None:
                torch.random.set_rng_state(torch_state)
            self._saved = None
        return False
