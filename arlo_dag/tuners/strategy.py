"""The search-strategy protocol of the tuners, and the cost estimate that orders a batch.

A tuner is three jobs: a **search strategy** (which configurations to try: Optuna's samplers, a DEAP
genetic algorithm), a **trial ledger** (:mod:`arlo_dag.tuners.ledger`) and **artefacts**
(:mod:`arlo_dag.tuners.artefacts`); the driver (:mod:`arlo_dag.tuners.driver`) runs the trials in between.
A strategy implements three methods::

    ask(n_free) -> list[Candidate]   # configurations to evaluate now; [] while it waits for results
    tell(candidate, result)          # the TrialResult of a candidate it asked for
    is_done() -> bool                # True once it will ask for nothing more

- ``ask`` may return fewer than ``n_free`` candidates (Optuna: at most ``n_free``, one per free worker)
  or more (the genetic tuner: a whole generation at once; the driver queues them longest-first and
  keeps every worker busy);
- every candidate is told exactly once; a candidate whose configuration and seeds equal another one's
  is evaluated once and both are told the same result (the second one's row has ``duplicate_of``);
- ``is_done`` True stops the asking; trials in flight still finish and are told.

To add a strategy: subclass :class:`SearchStrategy`, and give a :class:`~arlo_dag.tuners.base.Tuner`
subclass a ``_make_strategy()`` that returns it (see ``TunerOptuna`` and ``TunerGenetic``).
"""

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from arlo_dag.units.hyperparameter import HyperParameter, Integer, Numerical

if TYPE_CHECKING:
    from arlo_dag.tuners.trials import TrialResult

__all__ = ["Candidate", "SearchStrategy", "estimate_costs"]


@dataclass
class Candidate:
    """A configuration to evaluate.

    Attributes:
        number (int): its trial number (the table's ``trial``).
        hps (dict): ``{key: HyperParameter}`` of the tuned hyper-parameters.
        extra (dict): more columns of its row (genetic: ``generation``, ``agent``).
        handle (object): the strategy's own object for it (an Optuna trial, a DEAP individual).
    """

    # generic field types are strings: the hasher reads a dataclass's field types, and cannot hash dict[str, Any]
    number: int
    hps: "dict[str, HyperParameter]"
    extra: "dict[str, Any]" = field(default_factory=dict)
    handle: Any = None


class SearchStrategy(ABC):
    """The protocol above.  ``expected_trials`` (int or None): the table's length when the search ends
    (the progress bar's total)."""

    expected_trials: int | None = None

    @abstractmethod
    def ask(self, n_free: int) -> list[Candidate]:
        """Candidates to evaluate now.

        Args:
            n_free (int): workers free now (a hint: a strategy may return fewer or more).

        Returns:
            list[Candidate]: possibly empty (the strategy waits for results).
        """

    @abstractmethod
    def tell(self, candidate: Candidate, result: "TrialResult") -> None:
        """Take the :class:`~arlo_dag.tuners.trials.TrialResult` ``result`` of ``candidate`` (told once each)."""

    @abstractmethod
    def is_done(self) -> bool:
        """True once no candidate will be asked any more."""


def _features(hps: dict[str, HyperParameter]) -> dict[str, float]:
    """``{key: log(1 + |value|)}`` of the numeric hyper-parameters."""
    return {k: math.log1p(abs(float(hp.current_actual_value))) for k, hp in hps.items()
            if isinstance(hp, Numerical) and hp.current_actual_value is not None}


def _budget(hps: dict[str, HyperParameter]) -> float:
    """The product of the Integer hyper-parameters >= 1 (counts: estimators, iterations, epochs)."""
    out = 1.0
    for hp in hps.values():
        if isinstance(hp, Integer) and hp.current_actual_value is not None and hp.current_actual_value >= 1:
            out *= float(hp.current_actual_value)
    return out


def estimate_costs(candidates: list[Candidate],
                   history: list[tuple[dict[str, HyperParameter], float]]) -> list[float]:
    """A relative cost of each candidate (larger: longer), to submit the longest first.

    Args:
        candidates (list[Candidate]): the batch.
        history (list[tuple[dict, float]]): ``(hps, seconds)`` of earlier trials that ran (not duplicates).

    Returns:
        list[float]: with 3 or more earlier trials, their seconds fitted log-linearly on the
        ``log(1 + value)`` of the numeric hyper-parameters (least squares, a small ridge); with fewer, the
        budget: the product of the Integer hyper-parameters.
    """
    if len(history) < 3:
        return [_budget(c.hps) for c in candidates]
    keys = sorted(set().union(*(_features(h).keys() for h, _ in history)))
    if not keys:
        return [_budget(c.hps) for c in candidates]

    def row(hps):
        f = _features(hps)
        return [1.0] + [f.get(k, 0.0) for k in keys]

    x = np.array([row(h) for h, _ in history])
    y = np.log(np.maximum([s for _, s in history], 1e-6))
    ridge = 1e-3 * np.eye(x.shape[1])
    ridge[0, 0] = 0.0
    coef = np.linalg.solve(x.T @ x + ridge, x.T @ y)
    return [float(np.exp(np.clip(np.array(row(c.hps)) @ coef, -50, 50))) for c in candidates]
