"""The steady-state (asynchronous) search of :class:`~arlo_dag.tuners.genetic.TunerGenetic`
(``mode='steady_state'``): a new agent is bred and submitted as soon as a worker frees, instead of
once a whole generation has finished, as in asynchronous evolution (regularized / aging evolution,
Real et al. 2019; asynchronous PBT).

Trial ``t`` (numbered in the order they are asked, from 0):

- the first ``max(n_agents, lag)`` trials are first mutations of the block's configuration (the
  generational mode's generation 0);
- every later trial is a mutated clone of the winner of a tournament of 3 among its **parents' window**:
  the ``n_agents`` trials numbered ``t - lag - n_agents + 1 .. t - lag`` (with ``'best_performant_elitism'``
  the best of the trials up to ``t - lag`` joins them; with ``'pool_elitism'`` the window is the
  ``pool_size`` best of those trials instead);
- ``lag`` is twice the number of workers: trial ``t`` is asked once every trial up to ``t - lag`` is
  complete.  With one trial per worker in flight that holds almost always at once (a worker waits only
  while a trial older than ``lag`` trials is still running), and it makes the search a function of the
  seed and the worker count alone, never of which trial happened to finish first: same seed and same
  number of workers, same trials and same result.

It runs as many trials as the generational mode with the same arguments.  The table's ``generation``
column is ``t // n_agents`` and ``agent`` is ``t % n_agents`` (so the saved agents keep ARLO's names).
A failed trial has the worst fitness, and its offspring start from a fresh first mutation, as in the
generational mode.  Resume replays the table as that mode does; resumed on another number of workers
(another lag), the search differs from the first trial bred from the finished ones, and that trial and
the later ones are run again.  The number of workers is the executor's when the tuning starts (a
cluster still gaining workers gives a smaller lag).
"""

from typing import Any

import numpy as np
from deap import tools

from arlo_dag.tuners.strategy import Candidate, SearchStrategy
from arlo_dag.tuners.trials import TrialResult

# ``tuner`` is a TunerGenetic, typed Any: importing its class here would make an import cycle
__all__ = ["SteadyStateStrategy", "steady_state_lag"]

LAG_PER_WORKER = 2


def steady_state_lag(n_workers: int) -> int:
    """The lag (in trials) between a trial and the youngest of its possible parents: ``2 * n_workers``.

    Args:
        n_workers (int): trials in flight at once (the executor's workers; 1 for a serial run); below 1
            counts as 1.

    Returns:
        int: the lag.
    """
    return LAG_PER_WORKER * max(int(n_workers), 1)


class SteadyStateStrategy(SearchStrategy):
    """The steady-state genetic search as ask/tell (see the module docstring).

    Args:
        tuner (TunerGenetic): the tuner (its generator, mutation, tournament, table replay and hall of fame).
        n_workers (int): trials in flight at once; sets the lag (:func:`steady_state_lag`).
    """

    expected_trials: int  # always known: the generational mode's count

    def __init__(self, tuner: Any, n_workers: int) -> None:
        self.tuner = tuner
        self.lag = steady_state_lag(n_workers)
        self.expected_trials = tuner._expected_trials()
        self.n_random = max(tuner.n_agents, self.lag)
        tuner.local_prng = np.random.default_rng(tuner.seeder)  # the same problem gives the same search
        tuner.trial_number = 0
        tuner._replay = {row["trial"]: row for row in tuner.ledger.rows}
        tuner.hall_of_fame = tools.HallOfFame(1, similar=lambda a, b: a is b)
        self._base = tuner._genome()
        self._agents: list[Any] = []  # trial number -> individual (its fitness set once told)
        self._n_told = 0           # trials 0 .. _n_told - 1 all have their result

    def is_done(self) -> bool:
        """True once every trial of the search was asked."""
        return len(self._agents) >= self.expected_trials

    def ask(self, n_free: int) -> list[Candidate]:
        """Up to ``n_free`` new trials, in trial order; fewer (or none) while the next one's parents are
        not all complete."""
        out: list[Candidate] = []
        while len(out) < max(int(n_free), 1) and not self.is_done():
            t = len(self._agents)
            if t >= self.n_random and self._n_told <= t - self.lag:
                break  # its parents' window is not complete yet: ask again when a trial finishes
            ind = self._breed(t)
            self._agents.append(ind)
            self.tuner.trial_number = t + 1
            ind.trial = t
            n_agents = self.tuner.n_agents
            generation, agent = t // n_agents, t % n_agents
            hps = {k: hp for k, hp in ind.items() if hp.to_mutate}
            row = self.tuner._replayable_row(t, generation, hps)
            if row is not None:  # resumed: the table holds its result
                self._told(ind, row["status"] == "complete", row["eval_mean"])
                continue
            out.append(Candidate(number=t, hps=hps, handle=ind, extra={"generation": generation, "agent": agent}))
        return out

    def tell(self, candidate: Candidate, result: TrialResult) -> None:
        """Set the candidate's fitness and move the complete prefix on."""
        self._told(candidate.handle, result.status == "complete", result.eval_mean)

    # -- breeding ----------------------------------------------------------------------------------------------
    def _breed(self, t: int) -> Any:
        tuner = self.tuner
        if t < self.n_random:
            return tuner._mutate(tuner._clone(self._base), first_mutation=True)
        return tuner._mutate(tuner._clone(tuner._select(self._window(t))))

    def _window(self, t: int) -> list[Any]:
        """The trials trial ``t`` may descend from (see the module docstring)."""
        tuner = self.tuner
        last = t - self.lag  # every trial up to it is complete
        if tuner.tuning_mode == "pool_elitism":
            return tools.selBest(self._agents[:last + 1], tuner.pool_size)
        window = self._agents[max(0, last - tuner.n_agents + 1):last + 1]
        if tuner.tuning_mode == "best_performant_elitism":
            best = max(self._agents[:last + 1], key=lambda ind: ind.fitness)
            if all(best is not ind for ind in window):
                window = [*window, best]
        return window

    def _told(self, ind: Any, complete: bool, value: float) -> None:
        self.tuner._set_fitness(ind, complete, value)
        self.tuner.hall_of_fame.update([ind])
        while self._n_told < len(self._agents) and self._agents[self._n_told].fitness.valid:
            self._n_told += 1
        self.tuner.population = self._agents[-self.tuner.n_agents:]
