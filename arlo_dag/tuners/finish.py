"""The end of a tuning: the best agent learnt, its held-out re-evaluation, ``summary.json`` and the plots."""

import math
from typing import Any

import numpy as np

from arlo_dag.tuners.artefacts import draw_plots, save_pickle, write_summary
from arlo_dag.tuners.rundir import now
from arlo_dag.tuners.spreads import iqm_with_ci
from arlo_dag.tuners.trials import TrialPool, TrialResult, run_trial, seed_agent

# ``tuner`` is a Tuner, typed Any: importing its class here would make an import cycle
__all__ = ["learn_agent", "holdout_evaluation", "finish"]


def learn_agent(tuner: Any, agent: Any, res: TrialResult, train_data: Any, env: Any) -> Any:
    """Learn ``agent`` on the first tuning seed's input (cache hits) and set its ``block_eval``.

    Args:
        tuner (Tuner): the tuner (its input loader, metric and store).
        agent (Block): the block to learn (changed in place and returned).
        res (TrialResult): the trial whose first seed and ``eval_mean`` the agent takes.
        train_data, env: what ``tune()`` was given.
    """
    data, env_ = tuner._inputs(tuner._tuning_seeds()[:1], train_data, env)[0]
    seed_agent(agent, res.seeds[0], tuner.eval_metric)
    agent.learn(train_data=data, env=env_, store=tuner.store, executor=None, progress=False)
    agent.block_eval = res.eval_mean
    return agent


def holdout_evaluation(tuner: Any, best: Any, train_data: Any, env: Any) -> dict[str, Any] | None:
    """Re-evaluate ``best`` on the tuner's held-out seeds, one task per seed, in parallel.

    Returns:
        dict or None: ``seeds``, ``per_seed_evals``, ``eval_mean``, ``eval_std``, ``eval_iqm`` and
        ``eval_ci`` (the interquartile mean and its 95 % percentile bootstrap interval:
        :mod:`arlo_dag.tuners.spreads`), ``ci_confidence``, ``ci_method``, ``n_failed``,
        ``tuning_eval_mean``; None with ``n_holdout_seeds`` 0.
    """
    seeds = tuner._holdout_seeds()
    if not seeds:
        return None
    inputs = tuner._inputs(seeds, train_data, env)
    pool = TrialPool(tuner.executor)
    for i, (seed, inp) in enumerate(zip(seeds, inputs)):
        pool.submit(i, run_trial, -1, best, [inp], [seed], tuner.eval_metric, tuner.store)
    results = [pool.next_done(failed=lambda tag, exc: TrialResult(number=-1, status="failed", error=str(exc)))[1]
               for _ in seeds]
    evals = [r.eval_mean for r in results if r.status == "complete"]
    spread = iqm_with_ci(evals)
    return {"seeds": seeds, "per_seed_evals": evals,
            "eval_mean": float(np.mean(evals)) if evals else math.nan,
            "eval_std": float(np.std(evals)) if evals else math.nan,
            "eval_iqm": spread["iqm"], "eval_ci": [spread["ci_low"], spread["ci_high"]],
            "ci_confidence": spread["confidence"], "ci_method": spread["method"],
            "n_failed": sum(r.status != "complete" for r in results),
            "tuning_eval_mean": tuner.best_agent_eval}


def finish(tuner: Any, train_data: Any, env: Any) -> tuple[Any, float | None]:
    """Learn the best configuration, re-evaluate it on the held-out seeds, write ``best_agent.pkl`` and
    ``summary.json``, draw the plots; return ``(best_agent, best_agent_eval)`` (``(None, None)`` when no
    trial succeeded)."""
    ledger = tuner.ledger
    best_row = ledger.best
    if best_row is None:
        tuner.logger.error(f"Tuner '{tuner.obj_name}': no trial succeeded.")
        return None, None
    best = tuner.make_agent(ledger.hps_of_row(best_row))
    best_res = TrialResult(number=best_row["trial"], status="complete", seeds=list(best_row["seeds"]),
                           eval_mean=best_row["eval_mean"])
    tuner.best_agent = learn_agent(tuner, best, best_res, train_data, env)
    tuner.best_agent_eval = float(ledger.score_of(best_row))  # the mean, or the IQM with objective='iqm'
    tuner.holdout = holdout_evaluation(tuner, best, train_data, env)
    save_pickle(tuner.run_dir, "best_agent.pkl", tuner.best_agent)
    rows, record = ledger.rows, tuner.problem_record
    tuner._summary = {
        "tuner": type(tuner).__name__, "obj_name": tuner.obj_name, "run_dir": tuner.run_dir,
        "study_name": tuner.study_name, "metric": tuner.eval_metric.obj_name,
        "direction": tuner.eval_metric.direction, "n_trials": len(rows),
        "n_trials_run_this_call": tuner.n_trials_run, "n_evaluations_run_this_call": tuner.n_evaluations_run,
        "n_duplicates": sum(r.get("duplicate_of") is not None for r in rows),
        "n_failed": sum(r["status"] not in ("complete", "pruned") for r in rows),
        "n_pruned": sum(r["status"] == "pruned" for r in rows), "pruner": getattr(tuner, "pruner_label", None),
        "best_trial": best_row["trial"],
        "best_eval_mean": tuner.best_agent_eval, "best_eval_std_over_seeds": best_row["eval_std"],
        "tuning_seeds": list(best_row["seeds"]), "best_params": ledger.params_of_row(best_row),
        "best_params_index": ledger.indices_of_row(best_row), "problem_fingerprint": tuner.problem_fingerprint,
        "holdout": tuner.holdout, "tuning_seconds": tuner.tuning_seconds,
        "created": record.get("created"), "last_resumed": record.get("last_resumed"),
        "finished": now(), "best_agent_file": "best_agent.pkl", "best_trial_agent_file": best_row.get("agent_file")}
    write_summary(tuner.run_dir, tuner._summary)
    tuner.heatmap_path = draw_plots(tuner).get("heatmap")
    tuner.is_tune_successful = True
    holdout = tuner.holdout
    tuner.logger.info(f"best trial {best_row['trial']}: {tuner.best_agent_eval:.6g} (tuning), "
                      + (f"{holdout['eval_mean']:.6g} +- {holdout['eval_std']:.3g} (IQM {holdout['eval_iqm']:.6g}, 95 % "
                         f"CI [{holdout['eval_ci'][0]:.6g}, {holdout['eval_ci'][1]:.6g}]) on {len(holdout['seeds'])} "
                         "held-out seeds" if holdout else "no held-out seeds"))
    return tuner.best_agent, tuner.best_agent_eval
