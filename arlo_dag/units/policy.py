"""The :class:`BasePolicy` container every model generation block outputs, and the small
picklable policies arlo_dag builds on an approximator (:class:`GreedyQPolicy`,
:class:`ApproximatorPolicy`).

Every class here lives at module level, so a policy in a :class:`~arlo_dag.BlockOutput` pickles into
the cache and travels to Dask workers.
"""

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from arlo_dag.core.errors import ArloValueError
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.units.forest_predict import forest_q_values

__all__ = ["BasePolicy", "GreedyQPolicy", "ApproximatorPolicy", "REGRESSOR_TYPES", "Q_REGRESSOR_TYPES",
           "greedy_from_q"]

REGRESSOR_TYPES = ("action_regressor", "q_regressor", "generic_regressor")
Q_REGRESSOR_TYPES = ("action_regressor", "q_regressor")


def greedy_from_q(q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Row-wise argmax of a ``(n, n_actions)`` array, ties broken uniformly at random with ``rng``.

    Returns:
        numpy.ndarray of int, shape ``(n,)``.
    """
    q = np.asarray(q, dtype=float)
    best = q.max(axis=1, keepdims=True)
    ties = q == best
    counts = ties.sum(axis=1)
    choice = np.argmax(ties, axis=1)
    multi = np.flatnonzero(counts > 1)
    for i in multi:  # only rows with ties pay for a random draw
        choice[i] = rng.choice(np.flatnonzero(ties[i]))
    return choice


class GreedyQPolicy:
    """The greedy policy of a Q-function approximator; ties broken at random with its own PRNG.

    Args:
        approximator: anything with ``predict(states)`` returning Q-values of every action.
        n_actions (int): the number of actions.
        seed (int, 0): seed of the tie-breaking generator (:meth:`set_local_prng` reseeds it).
    """

    def __init__(self, approximator: Any, n_actions: int, seed: int = 0) -> None:
        self.approximator = approximator
        self.n_actions = int(n_actions)
        self.set_local_prng(seed)

    def set_local_prng(self, seed: int) -> None:
        self._rng = np.random.default_rng(int(seed))

    def draw_action(self, state: Any) -> np.ndarray:
        q = np.asarray(self.approximator.predict(np.atleast_2d(np.asarray(state, dtype=float))))
        return np.array([int(greedy_from_q(q.reshape(1, -1), self._rng)[0])])


class ApproximatorPolicy:
    """A deterministic policy whose action is the approximator's output (``generic_regressor``).

    Args:
        approximator: anything with ``predict(states)``.
    """

    def __init__(self, approximator: Any) -> None:
        self.approximator = approximator

    def draw_action(self, state: Any) -> np.ndarray:
        out = np.asarray(self.approximator.predict(np.atleast_2d(np.asarray(state, dtype=float))))
        return out.reshape(-1)


class BasePolicy(AbstractUnit):
    """A learnt policy.

    Args:
        policy: a MushroomRL policy, or any object with ``draw_action(state)``.
        regressor_type (str): 'action_regressor', 'q_regressor' or 'generic_regressor'.
        approximator (None): the approximator (anything with ``predict()`` on one or many samples);
            with it, :class:`DiscountedReward` can evaluate in batch.  For Q-regressor types it must
            return the Q-values of every action, shape ``(n_states, n_actions)``.
        obj_name (str, 'policy'), seeder (int, 2), and the other :class:`AbstractUnit` arguments by
            keyword (``**unit_args``).

    Raises:
        ArloValueError: on an unknown ``regressor_type``, a policy without ``draw_action`` or an
            approximator without ``predict``.
    """

    def __init__(self, policy: Any, regressor_type: str, approximator: Any = None, obj_name: str = "policy",
                 seeder: int = 2, **unit_args: Any) -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, **unit_args)
        if regressor_type not in REGRESSOR_TYPES:
            raise ArloValueError(f"BasePolicy '{obj_name}': 'regressor_type' must be one of {REGRESSOR_TYPES}, "
                                 f"got {regressor_type!r}.")
        if not hasattr(policy, "draw_action"):
            raise ArloValueError(f"BasePolicy '{obj_name}': 'policy' must have a draw_action() method.")
        if approximator is not None and not hasattr(approximator, "predict"):
            raise ArloValueError(f"BasePolicy '{obj_name}': 'approximator' must have a predict() method.")
        self.policy = policy
        self.regressor_type = regressor_type
        self.approximator = approximator

    @property
    def is_q_policy(self) -> bool:
        """True for 'action_regressor' / 'q_regressor' policies with an approximator (a Q-function)."""
        return self.approximator is not None and self.regressor_type in Q_REGRESSOR_TYPES

    def draw_action(self, state: Any) -> Any:
        return self.policy.draw_action(state)

    def predict_q(self, states: ArrayLike) -> np.ndarray:
        """Q-values of every action on many states, shape ``(n_states, n_actions)``.

        Raises:
            ArloValueError: the policy is not a Q-regressor policy with an approximator.
        """
        if not self.is_q_policy:
            raise ArloValueError(f"BasePolicy '{self.obj_name}': Q-values need an 'action_regressor' or 'q_regressor' "
                                 f"policy with an approximator (this one: {self.regressor_type!r}, approximator "
                                 f"{'set' if self.approximator is not None else 'None'}).")
        states = np.asarray(states, dtype=float)
        q = forest_q_values(self.approximator, states)  # scikit-learn forests: the same values, sooner
        if q is None:
            q = np.asarray(self.approximator.predict(states), dtype=float)
        return q.reshape(len(states), -1)

    def greedy_actions(self, states: ArrayLike, rng: np.random.Generator) -> list[np.ndarray]:
        """The deterministic actions of many states with one ``predict`` (batch evaluation).

        Q-regressor policies: argmax of the Q-values, ties broken at random with ``rng``; a list of
        ``array([a])``.  'generic_regressor' policies: the approximator's output, one row per state.

        Raises:
            ArloValueError: the policy has no approximator.
        """
        if self.approximator is None:
            raise ArloValueError(f"BasePolicy '{self.obj_name}' has no approximator: it cannot act in batch.")
        states = np.asarray(states, dtype=float)
        if self.regressor_type in Q_REGRESSOR_TYPES:
            return [np.array([int(a)]) for a in greedy_from_q(self.predict_q(states), rng)]
        out = np.asarray(self.approximator.predict(states))
        return list(out.reshape(len(states), -1))

    def make_deterministic(self) -> "BasePolicy":
        """Replace ``policy`` by the deterministic policy of the approximator, in place.

        Q-regressor policies become :class:`GreedyQPolicy` (argmax, random tie-breaking seeded from
        ``seeder``); 'generic_regressor' policies become :class:`ApproximatorPolicy` (the
        approximator's output).  A policy that is already one of these stays as it is.

        Returns:
            BasePolicy: self.

        Raises:
            ArloValueError: the policy has no approximator.
        """
        if self.approximator is None:
            raise ArloValueError(f"BasePolicy '{self.obj_name}': the policy has no approximator: it cannot be made "
                                 "deterministic.")
        if self.regressor_type in Q_REGRESSOR_TYPES:
            if not isinstance(self.policy, GreedyQPolicy):
                n_actions = getattr(self.approximator, "n_actions", None)
                if n_actions is None:
                    n_actions = getattr(getattr(self.policy, "_approximator", None), "n_actions", None)
                if n_actions is None:
                    raise ArloValueError(f"BasePolicy '{self.obj_name}': the approximator does not say its "
                                         "'n_actions'.")
                self.policy = GreedyQPolicy(self.approximator, n_actions, seed=self.seeder)
        elif not isinstance(self.policy, ApproximatorPolicy):
            self.policy = ApproximatorPolicy(self.approximator)
        return self
