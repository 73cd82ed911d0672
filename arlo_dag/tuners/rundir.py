"""A tuner's run directory, bound to the fingerprint of its problem (see :mod:`arlo_dag.tuners.identity`).

Where it is: the tuner's ``run_dir`` argument, else ``<checkpoint_log_path or 'arlo_runs'>/<obj_name>``;
``tune(run_dir=D)`` puts it at ``D/<obj_name>`` (the CLI passes its run's directory as ``D``, so that
the run's ``results.json`` and the tuner's files sit in one directory per run; several tuners of one
run, e.g. an automatic block's, each get their own sub-directory).  It holds::

    problem.json              the problem's fingerprint and description; 'created', 'last_resumed',
                              'study_name'
    trials.jsonl / trials.csv / trials.parquet   the trial table (see arlo_dag.tuners.ledger)
    optuna_journal.log        the Optuna study (both tuners; optuna-dashboard opens it), or optuna.db
    agents/                   saved agents: trial_00017.pkl (Optuna), my_ddpg_Gen_3_Agent_2_trial_00017.pkl
    best_agent.pkl, summary.json, heatmap_hyperparameters.html (and the report, when drawn)

Binding (:func:`bind_run_dir`): a directory made for the same problem is resumed; one made for another
problem (or without ``problem.json``) is moved aside, untouched, to ``<run_dir>.<its fingerprint[:8]>``
and a new one starts, or the directory an earlier run of this same problem was moved to comes back.
"""

import datetime
import os
from collections.abc import Callable
from typing import Any

from arlo_dag.tuners.identity import explain_changes, read_problem, write_problem

__all__ = ["bind_run_dir", "now"]


def now() -> str:
    """The local time, ISO format, to the second."""
    return datetime.datetime.now().isoformat(timespec="seconds")


def _move_aside(run_dir: str, old: dict[str, Any] | None) -> str:
    stem = f"{run_dir}.{old['fingerprint'][:8]}" if old is not None else f"{run_dir}.unversioned"
    target, k = stem, 2
    while os.path.exists(target):
        target, k = f"{stem}.{k}", k + 1
    os.replace(run_dir, target)
    return target


def bind_run_dir(run_dir: str, problem: dict[str, Any], resume: bool, logger: Any, owner: str,
                 extras: Callable[[dict[str, Any] | None], dict[str, Any]]) -> tuple[bool, dict[str, Any]]:
    """Make ``run_dir`` hold ``problem``'s run directory.

    Args:
        run_dir (str): the directory.
        problem (dict): :func:`~arlo_dag.tuners.identity.problem_identity`'s result.
        resume (bool): False moves the same problem's directory aside too and starts afresh.
        logger (Logger): says what happened (``info`` / ``warning``).
        owner (str): the tuner's name (in messages; ``obj_name`` of a new ``problem.json``).
        extras (callable): ``extras(old_problem_or_None) -> dict`` of more ``problem.json`` fields.

    Returns:
        tuple: ``(resumed, record)``: whether an earlier run is continued, and the ``problem.json`` written.

    Raises:
        OSError: the directory cannot be made, moved or written.
    """
    run_dir = os.path.normpath(run_dir)
    old = read_problem(run_dir) if os.path.isdir(run_dir) else None
    occupied = os.path.isdir(run_dir) and bool(os.listdir(run_dir))
    if occupied and old is not None and old["fingerprint"] == problem["fingerprint"] and resume:
        return True, write_problem(run_dir, {**old, **problem}, last_resumed=now(), **extras(old))
    if occupied:
        moved_to = _move_aside(run_dir, old)
        if old is not None and old["fingerprint"] == problem["fingerprint"]:
            logger.info(f"Tuner '{owner}': resume=False: the previous run of this problem was moved to "
                        f"'{moved_to}'; a new study starts in '{run_dir}'.")
        else:
            logger.warning(f"Tuner '{owner}': the tuning problem changed since the run in '{run_dir}' ("
                           + "; ".join(explain_changes(old, problem))
                           + f"): that run was moved, untouched, to '{moved_to}', and a new study starts.")
    earlier = f"{run_dir}.{problem['fingerprint'][:8]}"
    again = read_problem(earlier) if resume and os.path.isdir(earlier) else None
    if again is not None and again["fingerprint"] == problem["fingerprint"]:
        if os.path.isdir(run_dir):
            os.rmdir(run_dir)  # empty
        os.replace(earlier, run_dir)
        logger.warning(f"Tuner '{owner}': this problem was tuned before; its run directory '{earlier}' is moved "
                       f"back to '{run_dir}' and resumed.")
        return True, write_problem(run_dir, {**again, **problem}, last_resumed=now(), **extras(again))
    os.makedirs(run_dir, exist_ok=True)
    return False, write_problem(run_dir, problem, obj_name=owner, created=now(), last_resumed=None, **extras(None))
