"""The trial ledger of a tuning: the table, its files, resume, the best trial and the one tie-break.

One row per finished trial, kept **in trial order** (``trial`` ascending, whatever order trials finish
in).  The columns:

- ``trial`` (int), ``generation`` / ``agent`` (genetic tuner), ``status`` ('complete', 'failed' or
  'pruned': stopped by the Optuna tuner's pruner, see :mod:`arlo_dag.tuners.pruning`), ``eval_mean``
  (a pruned trial's: its last reported value; only complete trials can be the best), ``eval_std``,
  ``n_seeds``, ``pruned_step`` (int or None: the step of a pruned trial's last report);
- lists: ``seeds``, ``per_seed_evals``, ``stages_run`` (stages that ran, not cache hits);
- ``duration_s`` (driver wall time), ``worker_seconds``, ``stage_seconds``, ``cache_hits``,
  ``cache_misses``, ``worker``, ``error``, ``finished_at``, ``agent_file``;
- ``duplicate_of`` (int or None): the trial whose evaluation this one reused, because it had the same
  hyper-parameters and seeds (no work was run for it);
- ``param:<flat name>`` (numbers as they are; other values in a readable form) and, for a
  categorical, ``param_index:<flat name>`` (its index into ``possible_values``, from which the value
  is rebuilt exactly).  The **flat name** is the same for every tuner: ``<block obj_name>.<key>``
  (a pipeline's own keys already are; a block tuned alone gets its ``obj_name`` in front).

Files in the run directory: ``trials.jsonl`` (appended as each trial ends: a crash loses nothing;
the last line of a trial number wins, a line cut by a crash is skipped), ``trials.csv`` (lists as
JSON text) and ``trials.parquet`` (lists as list columns).  The two tables are derived views: rewriting
them costs ~30 ms per trial and grows with the table, so during a tuning they are written at most every
:data:`TABLE_WRITE_INTERVAL_S` seconds (:meth:`TrialLedger.write_tables_if_due`) and always when the
tuning ends or is interrupted; resume, :func:`~arlo_dag.tuners.results.load_tuning` and the report read
``trials.jsonl`` first.
"""

import bisect
import json
import os
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from arlo_dag.core.errors import ArloValueError
from arlo_dag.tuners.identity import choice_index, readable_choice
from arlo_dag.units.hyperparameter import Categorical, HyperParameter

if TYPE_CHECKING:
    from arlo_dag.engine.metric import Metric

__all__ = ["TrialLedger", "PARAM", "PARAM_INDEX", "LIST_COLUMNS", "read_jsonl_rows", "TABLE_WRITE_INTERVAL_S"]

PARAM = "param:"
PARAM_INDEX = "param_index:"
LIST_COLUMNS = ("seeds", "per_seed_evals", "stages_run")
TABLE = "trials.jsonl"
TABLE_WRITE_INTERVAL_S = 10.0  # trials.csv / trials.parquet during a tuning: at most this often


def _as_list(value: Any) -> list[Any]:
    """A list column's value: lists stay, JSON text (tables of earlier versions) is parsed."""
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError:
            return [value]
    if isinstance(value, (list, tuple, np.ndarray)):
        return list(value)
    return [] if value is None else [value]


def read_jsonl_rows(path: str) -> list[dict[str, Any]]:
    """The rows of a ``trials.jsonl`` in trial order (the last line of a number wins; cut lines skipped).

    Args:
        path (str): the file.

    Raises:
        OSError: the file cannot be read.
    """
    by_number: dict[Any, dict[str, Any]] = {}
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except ValueError:  # a line cut by a crash
                continue
            if isinstance(row, dict) and "trial" in row:
                for col in LIST_COLUMNS:
                    if col in row:
                        row[col] = _as_list(row[col])
                by_number[row["trial"]] = row
    return [by_number[k] for k in sorted(by_number)]


class TrialLedger:
    """The trial table of one tuning (see the module docstring).

    Args:
        run_dir (str): the run directory (it must exist before the first :meth:`put`).
        metric (Metric): ranks the trials; :meth:`Metric.improves_on` is the tie-break (strictly better
            wins, so the earliest of equal trials stays the best).
        tuned (dict): ``{key: HyperParameter}`` of the tuned hyper-parameters.
        flat (dict): ``{key: flat name}`` (see :func:`arlo_dag.tuners.identity.flat_names`).
        owner (str): the tuner's name, for error messages.
        score (str, 'eval_mean'): the column trials are ranked by: 'eval_mean', or 'eval_iqm' (the
            interquartile mean over the trial's seeds; a row without it is ranked by its mean).
    """

    def __init__(self, run_dir: str, metric: "Metric", tuned: dict[str, HyperParameter], flat: dict[str, str],
                 owner: str, score: str = "eval_mean") -> None:
        self.run_dir = run_dir
        self.score = score
        self.metric = metric
        self.tuned = dict(tuned)
        self.flat = dict(flat)
        self.owner = owner
        self.rows: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None
        self._like: dict[tuple[Any, ...], dict[str, Any]] | None = None  # {identity: first complete row}, on first use
        self._tables_written: float | None = None  # time.monotonic() of the last write_tables (None: not yet)

    # -- rows ------------------------------------------------------------------------------------------------
    @property
    def path(self) -> str:
        """``trials.jsonl`` in the run directory."""
        return os.path.join(self.run_dir, TABLE)

    def load(self, resume: bool) -> list[dict[str, Any]]:
        """Read ``trials.jsonl`` back when ``resume``; else delete it.  Returns the rows."""
        self.rows, self.best = [], None
        if resume and os.path.exists(self.path):
            self.rows = read_jsonl_rows(self.path)
            self.rewrite()
        elif os.path.exists(self.path):
            os.remove(self.path)
        self.update_best()
        return self.rows

    def put(self, row: dict[str, Any]) -> bool:
        """Add ``row`` in trial order (replacing a row of the same number), append it to ``trials.jsonl``;
        return True when it is the new best."""
        numbers = [r["trial"] for r in self.rows]
        i = bisect.bisect_left(numbers, row["trial"])
        if i < len(numbers) and numbers[i] == row["trial"]:
            self.rows[i] = row
            self._like = None
        else:
            self.rows.insert(i, row)
            if self._like is not None and row["status"] == "complete":
                self._like.setdefault(self.row_identity(row), row)
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(row, default=str) + "\n")
        if row["status"] == "complete" and self.better(self.score_of(row), self.best):
            self.best = row
            return True
        return False

    def drop_from(self, number: int) -> None:
        """Drop the rows of trial ``number`` and every later trial (rewriting the files)."""
        self.rows = [r for r in self.rows if r["trial"] < number]
        self.rewrite()
        self.update_best()

    def row(self, number: int) -> dict[str, Any] | None:
        """The row of trial ``number``, or None."""
        return next((r for r in self.rows if r["trial"] == number), None)

    def better(self, value: float, best_row: dict[str, Any] | None) -> bool:
        """True when ``value`` is strictly better than ``best_row``'s evaluation (or there is no best): the
        one tie-break of the tuners."""
        return self.metric.improves_on(value, None if best_row is None else self.score_of(best_row))

    def score_of(self, row: dict[str, Any]) -> float:
        """The value ``row`` is ranked by (its :attr:`score` column, else its mean)."""
        value = row.get(self.score)
        return row["eval_mean"] if value is None else value

    def update_best(self) -> None:
        """Find the best row again (after the rows changed)."""
        self._like = None
        self.best = None
        for row in self.rows:
            if row["status"] == "complete" and self.better(self.score_of(row), self.best):
                self.best = row

    def rewrite(self) -> None:
        """Write ``trials.jsonl`` again from the rows in memory (atomically)."""
        if not os.path.isdir(self.run_dir):
            return
        with open(self.path + ".tmp", "w", encoding="utf-8") as fh:
            for row in self.rows:
                fh.write(json.dumps(row, default=str) + "\n")
        os.replace(self.path + ".tmp", self.path)

    # -- hyper-parameters <-> columns ------------------------------------------------------------------------
    def param_columns(self, hps: dict[str, HyperParameter]) -> dict[str, Any]:
        """The columns of the hyper-parameters ``hps`` (``{key: HyperParameter}``): ``param:<flat>`` and, for a
        categorical, ``param_index:<flat>``.

        Raises:
            ArloValueError: a categorical value not in its ``possible_values``.
        """
        out: dict[str, Any] = {}
        for key, hp in hps.items():
            name, value = self.flat.get(key, key), hp.current_actual_value
            out[f"{PARAM}{name}"] = readable_choice(value)
            if isinstance(hp, Categorical) and hp.possible_values is not None:
                index = choice_index(hp, value)
                if index is None:  # cannot happen for a validated value; never record a wrong index
                    raise ArloValueError(f"Tuner '{self.owner}': value {value!r} of '{key}' is not one of its "
                                         "'possible_values'.")
                out[f"{PARAM_INDEX}{name}"] = index
        return out

    def identity(self, hps: dict[str, HyperParameter], seeds: list[int]) -> tuple[Any, ...]:
        """A hashable identity of a configuration and its seeds: trials with equal identities compute the same."""
        return self._identity(self.param_columns(hps), seeds)

    def row_identity(self, row: dict[str, Any]) -> tuple[Any, ...]:
        """The :meth:`identity` of a table row (from its columns; a missing column counts as None)."""
        return self._identity(row, row.get("seeds") or [])

    def _identity(self, columns: dict[str, Any], seeds: list[int]) -> tuple[Any, ...]:
        """The identifying columns (``param_index:`` of categoricals, ``param:`` of the others) and the seeds."""
        out = []
        for key, hp in sorted(self.tuned.items()):
            name = self.flat.get(key, key)
            col = f"{PARAM_INDEX}{name}" if isinstance(hp, Categorical) else f"{PARAM}{name}"
            out.append((col, columns.get(col)))
        return tuple(out) + (("seeds", tuple(int(s) for s in seeds)),)

    def complete_row_like(self, identity: tuple[Any, ...]) -> dict[str, Any] | None:
        """The first complete row with this identity, or None."""
        if self._like is None:
            self._like = {}
            for row in self.rows:
                if row["status"] == "complete":
                    self._like.setdefault(self.row_identity(row), row)
        return self._like.get(identity)

    def hps_of_row(self, row: dict[str, Any]) -> dict[str, HyperParameter]:
        """``{key: HyperParameter}`` of a row: categoricals by ``param_index:`` into ``possible_values`` (lists and
        objects are rebuilt exactly), numbers by ``param:``.

        Raises:
            ArloValueError: a categorical without a valid index (a table is never guessed from its text).
        """
        out = {}
        for key, hp in self.tuned.items():
            name = self.flat.get(key, key)
            if isinstance(hp, Categorical):
                index = row.get(f"{PARAM_INDEX}{name}")
                if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                        or not 0 <= index < len(hp.possible_values):
                    raise ArloValueError(f"Tuner '{self.owner}': the trial table has no valid index "
                                         f"'{PARAM_INDEX}{name}' ({index!r}) into the {len(hp.possible_values)} "
                                         f"'possible_values' of '{key}'.")
                out[key] = hp.with_value(hp.possible_values[int(index)])
            else:
                if f"{PARAM}{name}" not in row:
                    raise ArloValueError(f"Tuner '{self.owner}': the trial table has no column '{PARAM}{name}'.")
                out[key] = hp.with_value(row[f"{PARAM}{name}"])
        return out

    @staticmethod
    def params_of_row(row: dict[str, Any]) -> dict[str, Any]:
        """``{flat name: readable value}`` of a row."""
        return {k[len(PARAM):]: v for k, v in row.items() if k.startswith(PARAM)}

    @staticmethod
    def indices_of_row(row: dict[str, Any]) -> dict[str, Any]:
        """``{flat name: index}`` of a row's categoricals."""
        return {k[len(PARAM_INDEX):]: v for k, v in row.items() if k.startswith(PARAM_INDEX)}

    # -- tables ----------------------------------------------------------------------------------------------
    def dataframe(self) -> Any:
        """The table as a pandas DataFrame in trial order: list columns hold lists; a column mixing numbers
        with other values holds their text."""
        import pandas as pd

        df = pd.DataFrame(self.rows)
        for col in df.columns:
            if col in LIST_COLUMNS:
                df[col] = df[col].map(_as_list)
            elif df[col].dtype == object:
                values = df[col].dropna()
                if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                    df[col] = df[col].map(lambda v: None if v is None else str(v))
        return df

    def write_tables_if_due(self, interval_s: float | None = None) -> bool:
        """:meth:`write_tables` (both tables) unless they were written in the last ``interval_s`` seconds
        (default :data:`TABLE_WRITE_INTERVAL_S`).  Returns whether it wrote."""
        interval_s = TABLE_WRITE_INTERVAL_S if interval_s is None else interval_s
        if self._tables_written is not None and time.monotonic() - self._tables_written < interval_s:
            return False
        self.write_tables(parquet=True)
        return True

    def write_tables(self, parquet: bool = True) -> None:
        """Write ``trials.csv`` (lists as JSON text) and, when ``parquet``, ``trials.parquet`` (list columns)."""
        self._tables_written = time.monotonic()
        if not self.rows or not os.path.isdir(self.run_dir):
            return
        df = self.dataframe()
        text = df.copy()
        for col in LIST_COLUMNS:
            if col in text.columns:
                text[col] = text[col].map(json.dumps)
        tmp = os.path.join(self.run_dir, "trials.csv.tmp")
        text.to_csv(tmp, index=False)
        os.replace(tmp, os.path.join(self.run_dir, "trials.csv"))
        if parquet:
            tmp = os.path.join(self.run_dir, "trials.parquet.tmp")
            df.to_parquet(tmp, index=False)
            os.replace(tmp, os.path.join(self.run_dir, "trials.parquet"))
