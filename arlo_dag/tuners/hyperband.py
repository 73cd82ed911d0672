"""Hyperband whose promotions continue: successive halving over a block's declared budget.

``TunerOptuna(..., strategy="hyperband", eta=3)`` tunes a pipeline or block one of whose tuned
hyper-parameters is a block's declared budget (FQI's ``n_iterations``, an online block's ``n_epochs``:
``budget_params`` on the block class) as Hyperband does (Li et al., JMLR 2018): brackets of successive
halving, from many configurations at a small budget to few at the largest, the range of the budget
hyper-parameter (``range_of_values``) giving the smallest budget ``r`` and the largest ``R``.  In a bracket,
each rung evaluates its configurations at its budget and promotes the best ``1/eta`` of them to the next
rung's budget, ``eta`` times larger.

A promoted configuration is an ordinary trial with a larger budget, and its stages continue from the
budget point the lower rung stored (see :mod:`arlo_dag.engine.continuation`): FQI fits only the
iterations between the two rungs, an online block only the epochs, and the result is bitwise the one a
run from scratch gives.  So the bracket costs what its configurations' largest budgets cost, not the sum
of every rung's budgets; Ray Tune's and Optuna's schedulers restart or stop a trial instead.

New configurations are drawn by the study's sampler (TPE: a BOHB-like model over the trials so far, every
budget together; RANDOM: Hyperband as published), their budget fixed to the rung's; promotions are
enqueued.  Each row of the trial table carries ``bracket``, ``rung`` and ``budget``.  A resumed hyperband
tuning runs its schedule again: its evaluations already in the table are told from it (``duplicate_of``)
and cost nothing.
"""

import math
from typing import Any

from arlo_dag.core.errors import ArloValueError
from arlo_dag.tuners.strategy import Candidate, SearchStrategy
from arlo_dag.tuners.studies import tell
from arlo_dag.tuners.trials import TrialResult
from arlo_dag.units.hyperparameter import HyperParameter, Integer

__all__ = ["HyperbandStrategy", "brackets", "budget_key"]


def brackets(r_min: int, r_max: int, eta: int) -> list[list[tuple[int, int]]]:
    """Hyperband's schedule: a list of brackets, each a list of rungs ``(n_configurations, budget)``.

    Bracket ``s`` (``s_max`` down to 0, ``s_max = floor(log_eta(r_max / r_min))``) starts
    ``ceil((s_max + 1) / (s + 1) * eta**s)`` configurations at ``r_max * eta**-s`` (rounded, at least
    ``r_min``), and each rung keeps ``floor(n / eta)`` of them at ``eta`` times the budget (the last at
    ``r_max``).

    Raises:
        ArloValueError: ``eta`` < 2, or budgets not ``1 <= r_min < r_max``.
    """
    if not (isinstance(eta, int) and eta >= 2):
        raise ArloValueError(f"hyperband: 'eta' must be an int >= 2, got {eta!r}.")
    if not (1 <= r_min < r_max):
        raise ArloValueError(f"hyperband: the budget's range must be 1 <= low < high, got [{r_min}, {r_max}].")
    s_max = int(math.floor(math.log(r_max / r_min, eta) + 1e-9))
    out: list[list[tuple[int, int]]] = []
    for s in range(s_max, -1, -1):
        n = int(math.ceil((s_max + 1) / (s + 1) * eta ** s))
        rungs = []
        for i in range(s + 1):
            n_i = max(1, int(math.floor(n * eta ** -i)))
            r_i = r_max if i == s else max(r_min, int(round(r_max * eta ** (i - s))))
            rungs.append((n_i, r_i))
        out.append(rungs)
    return out


def budget_key(block_to_opt: Any, tuned: dict[str, HyperParameter], flat: dict[str, str]) -> str | None:
    """The key of the tuned hyper-parameter that is a block's declared budget (None when there is none).

    Raises:
        ArloValueError: two tuned hyper-parameters are budgets, or the budget is not an Integer with a range.
    """
    blocks = getattr(block_to_opt, "list_of_block_objects", None) or [block_to_opt]
    budgets = {f"{b.obj_name}.{name}" for b in blocks for name in getattr(type(b), "budget_params", ())}
    found = [k for k in tuned if flat[k] in budgets]
    if len(found) > 1:
        raise ArloValueError(f"hyperband: several tuned hyper-parameters are budgets ({[flat[k] for k in found]}); "
                             "tune one.")
    if not found:
        return None
    hp = tuned[found[0]]
    if not isinstance(hp, Integer) or not hp.range_of_values:
        raise ArloValueError(f"hyperband: the budget {flat[found[0]]} must be an Integer with a range_of_values.")
    return found[0]


class HyperbandStrategy(SearchStrategy):
    """Ask/tell of Hyperband's brackets on an Optuna study (see the module docstring).

    Args:
        study (optuna.Study): the study asked and told.
        tuned (dict): ``{key: HyperParameter}`` of the tuned hyper-parameters.
        flat (dict): ``{key: flat name}`` (the study's parameter names).
        budget (str): the key of the budget hyper-parameter in ``tuned`` (an Integer with a range).
        eta (int): the halving rate (>= 2).
        seeds (list[int]): the tuning seeds (a user attribute of each trial).
        direction (str): 'maximize' or 'minimize'.
        logger (Logger): kept for messages.

    Raises:
        ArloValueError: ``eta`` < 2 or a budget range that is not ``1 <= low < high`` (see :func:`brackets`).
    """

    expected_trials: int  # the evaluations of the whole schedule

    def __init__(self, study: Any, tuned: dict[str, HyperParameter], flat: dict[str, str], budget: str, eta: int,
                 seeds: list[int], direction: str, logger: Any) -> None:
        self.study, self.tuned, self.flat, self.budget, self.eta = study, tuned, flat, budget, eta
        self.seeds, self.direction, self.logger = list(seeds), direction, logger
        self.distributions = {flat[k]: hp.to_optuna_distribution() for k, hp in tuned.items()}
        low, high = (int(v) for v in tuned[budget].range_of_values)  # type: ignore[attr-defined]  # an Integer
        self.schedule = brackets(low, high, eta)
        self.expected_trials = sum(n for rungs in self.schedule for n, _ in rungs)
        self.bracket, self.rung = 0, 0
        # the rung's configurations not asked yet: None (draw new ones) or [params]
        self.to_ask: list[dict[str, Any]] | None = None
        self.drawn = 0  # new configurations asked in this rung
        # trial number -> (params without the budget, value) of this rung
        self.results: dict[int, tuple[dict[str, Any], float | None]] = {}
        self.pending = 0  # asked in this rung, not told yet

    def _rung(self) -> tuple[int, int]:
        return self.schedule[self.bracket][self.rung]

    def is_done(self) -> bool:
        """True once the last bracket is done."""
        return self.bracket >= len(self.schedule)

    def ask(self, n_free: int) -> list[Candidate]:
        """Up to ``n_free`` trials of the current rung (new configurations, or the promoted ones)."""
        out: list[Candidate] = []
        while len(out) < n_free and not self.is_done():
            n, budget = self._rung()
            if self.to_ask is None:  # the bracket's first rung: new configurations
                if self.drawn >= n:
                    break
                self.study.enqueue_trial({self.flat[self.budget]: budget}, skip_if_exists=False)
                self.drawn += 1
            else:
                if not self.to_ask:
                    break
                self.study.enqueue_trial({**self.to_ask.pop(0), self.flat[self.budget]: budget},
                                         skip_if_exists=False)
            trial = self.study.ask(fixed_distributions=self.distributions)
            trial.set_user_attr("seeds", self.seeds)
            hps = {k: hp.with_value(hp.value_from_optuna(trial.params[self.flat[k]])) for k, hp in self.tuned.items()}
            self.pending += 1
            out.append(Candidate(number=trial.number, hps=hps, handle=trial,
                                 extra={"bracket": self.bracket, "rung": self.rung, "budget": budget}))
        return out

    def tell(self, candidate: Candidate, result: TrialResult) -> None:
        """Tell the study; once the rung is all told, promote its best to the next rung."""
        from optuna.trial import TrialState

        trial = candidate.handle
        params = {name: v for name, v in trial.params.items() if name != self.flat[self.budget]}
        if result.status == "complete":
            tell(self.study, trial, result.eval_mean)
            self.results[candidate.number] = (params, result.eval_mean)
        else:
            tell(self.study, trial, state=TrialState.FAIL)
            self.results[candidate.number] = (params, None)
        self.pending -= 1
        n, _ = self._rung()
        asked_all = (self.drawn >= n) if self.to_ask is None else not self.to_ask
        if asked_all and self.pending == 0:
            self._next_rung()

    def _next_rung(self) -> None:
        """Promote the best ``1/eta`` of the rung (failed trials last) or go on to the next bracket."""
        rungs = self.schedule[self.bracket]
        if self.rung + 1 < len(rungs):
            keep = rungs[self.rung + 1][0]
            sign = -1.0 if self.direction == "maximize" else 1.0
            done = sorted(self.results.items(),
                          key=lambda item: (item[1][1] is None, sign * (item[1][1] or 0.0), item[0]))
            self.to_ask = [params for _, (params, _) in done[:keep]]
            self.rung += 1
        else:
            self.bracket, self.rung, self.to_ask, self.drawn = self.bracket + 1, 0, None, 0
        self.results = {}
