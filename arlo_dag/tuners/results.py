"""Reading a tuner's run directory back: :func:`load_tuning`.

A run directory (see :mod:`arlo_dag.tuners.rundir` for where it is and what it holds) has the trial
table (:mod:`arlo_dag.tuners.ledger`: one row per trial in trial order, ``param:<flat name>`` columns,
lists as lists), ``summary.json``, ``problem.json``, the saved agents and the Optuna study, so that a
plotting script reads a whole tuning in a few lines::

    run = arlo_dag.load_tuning("arlo_runs/my_tuner")
    df = run.trials                                   # one row per trial, with 'agent_path'
    df.groupby("generation")["eval_mean"].max().plot()
    agent = run.load_agent(run.summary["best_trial"])
"""

import json
import os
import re
from typing import Any

from arlo_dag.core.errors import ArloValueError
from arlo_dag.core.unit import load
from arlo_dag.tuners.ledger import LIST_COLUMNS, PARAM, read_jsonl_rows

__all__ = ["TuningRun", "load_tuning"]

_TRIAL_FILE = re.compile(r"(?:^|_)trial_(\d+)\.pkl$")


def _read_json(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def _read_rows(run_dir: str) -> list[dict[str, Any]]:
    """The trial rows of ``trials.jsonl`` (see :func:`~arlo_dag.tuners.ledger.read_jsonl_rows`), else of
    ``trials.parquet`` / ``trials.csv`` (list columns as lists)."""
    path = os.path.join(run_dir, "trials.jsonl")
    if os.path.exists(path):
        return read_jsonl_rows(path)
    import pandas as pd

    for name, read in (("trials.parquet", pd.read_parquet), ("trials.csv", pd.read_csv)):
        path = os.path.join(run_dir, name)
        if os.path.exists(path):
            rows = read(path).to_dict("records")
            for row in rows:
                for col in LIST_COLUMNS:
                    if col in row:
                        value = row[col]
                        row[col] = json.loads(value) if isinstance(value, str) else list(value)
            return rows
    return []


class TuningRun:
    """A tuning read back from its run directory (see :func:`load_tuning`).

    Args:
        run_dir (str): the run directory (made absolute).

    Members:
        run_dir (str): the directory.
        trials (pandas.DataFrame): one row per finished trial: ``trial``, ``generation`` and ``agent``
            (genetic tuner), ``status``, ``eval_mean``, ``eval_std``, per-seed evaluations, timings,
            ``worker``, ``finished_at``, ``duplicate_of``, ``param:<flat name>`` (readable value) and
            ``param_index:<flat name>`` (index into a categorical's ``possible_values``), ``seeds`` /
            ``per_seed_evals`` / ``stages_run`` (lists), ``agent_file`` (relative, as written)
            and ``agent_path`` (absolute; None when that trial's agent was not saved).
        params (dict): ``{trial: {flat name: readable value}}``.
        problem (dict): ``problem.json`` (fingerprint, description, 'created', 'last_resumed').
        summary (dict): ``summary.json`` ({} before a tuning finished).
        best_agent_path (str or None): ``best_agent.pkl``.
    """

    def __init__(self, run_dir: str) -> None:
        import pandas as pd

        self.run_dir = os.path.abspath(run_dir)
        self.problem: dict[str, Any] = _read_json(os.path.join(self.run_dir, "problem.json")) or {}
        self.summary: dict[str, Any] = _read_json(os.path.join(self.run_dir, "summary.json")) or {}
        rows = _read_rows(self.run_dir)
        saved = self._saved_agent_files()
        for row in rows:
            rel = row.get("agent_file")
            if not isinstance(rel, str) or not rel:  # older tables, or not saved: look in agents/
                rel = saved.get(int(row["trial"]))
            path = os.path.join(self.run_dir, rel) if isinstance(rel, str) and rel else None
            row["agent_path"] = path if path is not None and os.path.exists(path) else None
        self.trials = pd.DataFrame(rows)
        self.params = {int(r["trial"]): {k[len(PARAM):]: v for k, v in r.items() if k.startswith(PARAM)}
                       for r in rows}
        best = os.path.join(self.run_dir, "best_agent.pkl")
        self.best_agent_path = best if os.path.exists(best) else None

    def _saved_agent_files(self) -> dict[int, str]:
        folder = os.path.join(self.run_dir, "agents")
        out: dict[int, str] = {}
        if os.path.isdir(folder):
            for name in sorted(os.listdir(folder)):
                m = _TRIAL_FILE.search(name)
                if m:
                    out[int(m.group(1))] = f"agents/{name}"
        return out

    def __len__(self) -> int:
        return len(self.trials)

    def __repr__(self) -> str:
        return (f"TuningRun({self.run_dir!r}, {len(self)} trials, "
                f"{int(self.trials['agent_path'].notna().sum()) if len(self) else 0} saved agents)")

    def records(self) -> list[dict[str, Any]]:
        """The trials as a list of dicts (one per trial)."""
        return self.trials.to_dict("records")

    def agent_paths(self) -> dict[int, str]:
        """``{trial: absolute path}`` of the trials whose agent was saved."""
        if not len(self):
            return {}
        saved = self.trials[self.trials["agent_path"].notna()]
        return {int(t): p for t, p in zip(saved["trial"], saved["agent_path"])}

    def load_agent(self, trial: int) -> Any:
        """The saved agent of trial number ``trial`` (the block with that trial's hyper-parameters and
        its ``block_eval``; learn it again, through the same store, to get its output as cache hits).

        Raises:
            ArloValueError: no such trial, or its agent was not saved (agents are saved every
                ``output_save_periodicity`` trials and at every new best).
        """

        paths = self.agent_paths()
        if int(trial) not in paths:
            known = sorted(int(t) for t in self.trials["trial"]) if len(self) else []
            why = "is not in the trial table" if int(trial) not in known else "has no saved agent"
            raise ArloValueError(f"load_tuning('{self.run_dir}'): trial {trial} {why} (saved agents: "
                                 f"{sorted(paths)}).")
        return load(paths[int(trial)])

    def agents(self) -> dict[int, Any]:
        """``{trial: agent}`` of every saved agent (loaded now)."""
        return {t: self.load_agent(t) for t in self.agent_paths()}

    def load_best_agent(self) -> Any:
        """``best_agent.pkl``: the best configuration, learnt.

        Raises:
            ArloValueError: the tuning has not finished (no ``best_agent.pkl``).
        """

        if self.best_agent_path is None:
            raise ArloValueError(f"load_tuning('{self.run_dir}'): there is no best_agent.pkl (has the tuning "
                                 "finished?).")
        return load(self.best_agent_path)


def load_tuning(run_dir: str | os.PathLike[str]) -> TuningRun:
    """Read a tuner's run directory: its trials with their params and scores, and their saved agents.

    Args:
        run_dir (str): the run directory (``arlo_runs/<obj_name>``, or the tuner's ``run_dir``).

    Returns:
        TuningRun: ``.trials`` (a DataFrame; ``agent_path`` per trial), ``.params``, ``.problem``,
        ``.summary``, ``.load_agent(trial)``, ``.agents()``, ``.load_best_agent()``.

    Raises:
        ArloValueError: ``run_dir`` is not a directory, or holds neither ``problem.json`` nor a trial table.
    """
    if not isinstance(run_dir, (str, os.PathLike)) or not os.path.isdir(run_dir):
        raise ArloValueError(f"load_tuning(): {run_dir!r} is not a directory.")
    run = TuningRun(os.fspath(run_dir))
    if not run.problem and not len(run):
        raise ArloValueError(f"load_tuning(): {os.fspath(run_dir)!r} is not a tuner's run directory (no problem.json, "
                             "no trials.jsonl / trials.parquet / trials.csv).")
    return run
