"""``FixedStartLQG``: our ``LQG`` with MushroomRL LQR's fixed initial state (reproduction (b), GPOMDP on LQR).

``LQR.generate(dimensions=3, max_pos=1, max_action=1)`` (mushroom-rl-benchmark's LQR) has no noise
and starts every episode at ``0.9 * max_pos`` in each dimension; our ``LQG`` draws its initial
state uniformly in ``[-max_pos, max_pos]``.  This subclass only changes ``reset()``.
"""

import numpy as np

from stages import LQG

__all__ = ["FixedStartLQG", "lqr_generate_matrices"]


def lqr_generate_matrices(dimensions, eps=0.1, index=0, scale=1.0):
    """A, B, Q, R of MushroomRL's ``LQR.generate(dimensions, eps=eps, index=index, scale=scale)``."""
    A, B = np.eye(dimensions), np.eye(dimensions)
    Q, R = eps * np.eye(dimensions) * scale, (1.0 - eps) * np.eye(dimensions) * scale
    Q[index, index], R[index, index] = (1.0 - eps) * scale, eps * scale
    return A, B, Q, R


class FixedStartLQG(LQG):
    """:class:`stages.LQG` whose ``reset()`` (no state given) returns ``initial_state``.

    Args:
        initial_state (sequence, None): the start of every episode; None: LQG's uniform draw.
        (and every argument of :class:`stages.LQG`)
    """

    def __init__(self, obj_name, initial_state=None, **kwargs):
        super().__init__(obj_name, **kwargs)
        self.initial_state = None if initial_state is None else np.array(initial_state, dtype=float).reshape(self.ds)

    def reset(self, state=None):
        if state is None and self.initial_state is not None:
            state = self.initial_state.copy()
        return LQG.reset(self, state)
