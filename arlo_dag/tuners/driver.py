"""The driver of a tuning: asks a :class:`~arlo_dag.tuners.strategy.SearchStrategy` for candidates, runs
them on the executor's workers and records each result in the ledger before telling the strategy.

Scheduling:

- **one trial per worker in flight**: at most ``TrialPool.n_slots`` (the executor's worker threads)
  trials are submitted at a time; a worker that frees up gets the next candidate at once, and when the
  queue is empty the strategy is asked for as many candidates as there are free workers;
- **longest first**: a batch (a whole generation for the genetic tuner) is queued by decreasing
  estimated cost (:func:`~arlo_dag.tuners.strategy.estimate_costs`: from the trials that already ran,
  else from the budget hyper-parameters), so the long trials do not end a generation alone;
- **duplicates collapsed**: a candidate with the same configuration and seeds as one in flight or queued
  waits for it instead of running; one equal to a complete row of the table reuses that row at once.
  Either way its own row is written (``duplicate_of`` names the trial whose evaluation it shares,
  ``worker_seconds`` is 0) and the strategy is told the same result.
"""

import dataclasses
import time
from typing import Any

from arlo_dag.core.errors import ArloValueError, HyperParameterError
from arlo_dag.tuners.artefacts import agent_file_name, save_pickle
from arlo_dag.tuners.rundir import now
from arlo_dag.tuners.spreads import iqm_with_ci
from arlo_dag.tuners.strategy import Candidate, SearchStrategy, estimate_costs
from arlo_dag.tuners.trials import TrialPool, TrialResult, run_trial
from arlo_dag.units.hyperparameter import HyperParameter

# ``tuner`` is a Tuner, typed Any: importing its class here would make an import cycle
__all__ = ["TrialDriver"]


class TrialDriver:
    """Run ``strategy``'s candidates for ``tuner``.

    Args:
        tuner (Tuner): a tuner in its ``tune()``: its ``trial_pool``, ``ledger``, ``progress_bar``, seeds and
            shared inputs are set.
        strategy (SearchStrategy): what to run.

    Raises:
        ArloValueError: the tuner has no trial pool (it is not in its ``tune()``).

    Members:
        n_evaluations (int): trials actually run on a worker (duplicates excluded).
    """

    def __init__(self, tuner: Any, strategy: SearchStrategy) -> None:
        self.tuner = tuner
        self.strategy = strategy
        self.ledger = tuner.ledger
        if tuner.trial_pool is None:
            raise ArloValueError(f"Tuner '{tuner.obj_name}': a TrialDriver runs inside tune() (no trial pool yet).")
        self.pool: TrialPool = tuner.trial_pool
        self.queue: list[tuple[Candidate, tuple[Any, ...]]] = []  # waiting for a worker, longest first
        # number -> (candidate, agent, identity, started)
        self.in_flight: dict[int, tuple[Candidate, Any, tuple[Any, ...], float]] = {}
        self.evaluating: dict[tuple[Any, ...], int] = {}  # identity -> number of the candidate queued or in flight
        self.twins: dict[int, list[Candidate]] = {}  # number -> [candidates waiting for its result]
        self.n_evaluations = 0
        self._since_save = 0
        self.history: list[tuple[dict[str, HyperParameter], float]] = []  # (hps, seconds) of the trials that ran
        for row in self.ledger.rows:
            if row.get("duplicate_of") is None and row["status"] == "complete" and row.get("worker_seconds"):
                try:
                    self.history.append((self.ledger.hps_of_row(row), float(row["worker_seconds"])))
                except (ArloValueError, HyperParameterError):
                    continue

    # -- the loop --------------------------------------------------------------------------------------------
    def run(self) -> None:
        """Ask, run and tell until the strategy is done and nothing is in flight."""
        while True:
            self._fill()
            if not self.in_flight:
                return
            number, res = self.pool.next_done(failed=self._lost_trial)
            candidate, agent, identity, started = self.in_flight.pop(number)
            self.n_evaluations += 1
            self.evaluating.pop(identity, None)
            if res.status == "complete":
                self.history.append((candidate.hps, res.seconds))
            self._record(candidate, agent, res, started)
            for twin in self.twins.pop(number, []):
                copy_ = dataclasses.replace(res, number=twin.number, seconds=0.0, stage_seconds=0.0, hits=0,
                                            misses=0, records=[], worker="")
                self._record(twin, None, copy_, started, duplicate_of=number)

    def _fill(self) -> None:
        """Submit queued candidates to free workers; ask the strategy for more while workers are free."""
        while True:
            while self.queue and len(self.in_flight) < self.pool.n_slots:
                self._submit(*self.queue.pop(0))
            free = self.pool.n_slots - len(self.in_flight)
            if free <= 0 or self.queue or self.strategy.is_done():
                return
            batch = self.strategy.ask(free)
            if not batch:
                return
            self._place(batch)

    def _place(self, batch: list[Candidate]) -> None:
        """Collapse duplicates of ``batch`` and queue the rest longest-first."""
        fresh = []
        for candidate in batch:
            identity = self.ledger.identity(candidate.hps, self.tuner.seeds)
            if identity in self.evaluating:
                self.twins.setdefault(self.evaluating[identity], []).append(candidate)
                continue
            row = self.ledger.complete_row_like(identity)
            if row is not None:
                res = TrialResult(number=candidate.number, status="complete", evals=list(row["per_seed_evals"]),
                                  eval_mean=row["eval_mean"], eval_std=row["eval_std"], seeds=list(row["seeds"]))
                self._record(candidate, None, res, time.time(), duplicate_of=row["trial"])
                continue
            self.evaluating[identity] = candidate.number
            fresh.append((candidate, identity))
        costs = estimate_costs([c for c, _ in fresh], self.history)
        order = sorted(range(len(fresh)), key=lambda i: -costs[i])  # stable: equal costs keep their order
        self.queue.extend(fresh[i] for i in order)

    def _submit(self, candidate: Candidate, identity: tuple[Any, ...]) -> None:
        tuner = self.tuner
        agent = tuner.make_agent(candidate.hps)
        self.in_flight[candidate.number] = (candidate, agent, identity, time.time())
        make_reporter = getattr(tuner, "epoch_reporter", None)  # TunerOptuna with a pruner (tuners.pruning)
        reporter = make_reporter(candidate) if make_reporter is not None else None
        self.pool.submit(candidate.number, run_trial, candidate.number, agent, tuner.shared_inputs, tuner.seeds,
                         tuner.eval_metric, tuner.store, reporter)

    def _lost_trial(self, number: int, exc: BaseException) -> TrialResult:
        return TrialResult(number=number, status="failed", seeds=list(self.tuner.seeds),
                           error=f"{type(exc).__name__}: {exc} (the task could not be run on the cluster)")

    # -- recording -------------------------------------------------------------------------------------------
    def _record(self, candidate: Candidate, agent: Any, res: TrialResult, started: float,
                duplicate_of: int | None = None) -> None:
        """Write ``res``'s row (saving its agent first when due), then tell the strategy."""
        tuner, ledger = self.tuner, self.ledger
        tuner.n_trials_run += 1
        if res.status == "pruned":
            tuner.logger.info(f"trial {candidate.number} pruned at step {res.pruned_step} ({res.eval_mean:.6g}).")
        elif res.status != "complete":
            tuner.logger.warning(f"trial {candidate.number} failed: {res.error}")
        agent = agent if agent is not None else tuner.make_agent(candidate.hps)
        agent.block_eval = res.eval_mean if res.status == "complete" else None
        is_best = res.status == "complete" and ledger.better(res.eval_mean, ledger.best)
        self._since_save += 1
        periodic = self._since_save >= tuner.output_save_periodicity
        agent_file = None
        if is_best or periodic:  # saved before its row is written: a row never names a missing file
            agent_file = agent_file_name(candidate.number, candidate.extra, tuner.block_to_opt.obj_name)
            save_pickle(tuner.run_dir, agent_file, agent)
        row = {"trial": candidate.number, **candidate.extra, "status": res.status, "eval_mean": res.eval_mean,
               "eval_std": res.eval_std, **_spread(res), "n_seeds": len(res.seeds), "seeds": list(res.seeds),
               "per_seed_evals": list(res.evals), "duration_s": time.time() - started,
               "worker_seconds": res.seconds, "stage_seconds": res.stage_seconds, "cache_hits": res.hits,
               "cache_misses": res.misses, "worker": res.worker, "error": res.error,
               "stages_run": [r["name"] for recs in res.records for r in recs
                              if "name" in r and r["status"] != "hit"],
               "duplicate_of": duplicate_of, "pruned_step": res.pruned_step, "finished_at": now(),
               "agent_file": agent_file,
               **ledger.param_columns(candidate.hps)}
        ledger.put(row)
        if is_best:
            save_pickle(tuner.run_dir, "best_agent.pkl", agent)
        if periodic:
            self._since_save = 0
        ledger.write_tables_if_due()  # trials.jsonl (put above) is the record; the tables are views
        tuner._on_row(row, candidate)
        tuner.progress_bar.tick(None if ledger.best is None else ledger.best["eval_mean"], res.eval_mean)
        self.strategy.tell(candidate, res)


def _spread(res: TrialResult) -> dict[str, float]:
    """The trial's IQM over its seeds and the interval's bounds (:func:`~arlo_dag.tuners.spreads.iqm_with_ci`;
    NaN for a trial that did not complete)."""
    if res.status != "complete" or not res.evals:
        return {"eval_iqm": float("nan"), "eval_ci_low": float("nan"), "eval_ci_high": float("nan")}
    spread = iqm_with_ci(res.evals)
    return {"eval_iqm": spread["iqm"], "eval_ci_low": spread["ci_low"], "eval_ci_high": spread["ci_high"]}
