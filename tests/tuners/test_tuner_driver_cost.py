"""The driver's per-trial cost: the trial tables written at most every few seconds, the
Optuna journal appended without fsync, and the report's fitted sections only with ``create_heatmap``."""

import json
import os

import pandas as pd

from arlo_dag.tuners import ledger as ledger_mod
from arlo_dag.tuners.ledger import TrialLedger
from arlo_dag.tuners.report import write_report
from arlo_dag.tuners.studies import UnsyncedJournalFileBackend, make_storage


class _Metric:
    def improves_on(self, value, best):
        return best is None or value > best


def _row(n):
    return {"trial": n, "status": "complete", "eval_mean": float(n), "eval_std": 0.0, "seeds": [1],
            "per_seed_evals": [float(n)], "stages_run": [], "param:x": n / 10}


def test_tables_are_written_at_most_every_interval_and_on_demand(tmp_path, monkeypatch):
    ledger = TrialLedger(str(tmp_path), _Metric(), {}, {}, "t")
    csv = tmp_path / "trials.csv"
    clock = [100.0]
    monkeypatch.setattr(ledger_mod.time, "monotonic", lambda: clock[0])
    ledger.put(_row(0))
    assert ledger.write_tables_if_due(5.0) and len(pd.read_csv(csv)) == 1  # the first one is written at once
    ledger.put(_row(1))
    clock[0] += 4.9
    assert not ledger.write_tables_if_due(5.0) and len(pd.read_csv(csv)) == 1
    clock[0] += 0.2
    assert ledger.write_tables_if_due(5.0) and len(pd.read_csv(csv)) == 2
    assert len(pd.read_parquet(tmp_path / "trials.parquet")) == 2
    ledger.put(_row(2))
    ledger.write_tables()  # the end of a tuning (or its interruption): always
    assert len(pd.read_csv(csv)) == 3
    # trials.jsonl, the durable record, got every row as it came
    assert [json.loads(line)["trial"] for line in open(tmp_path / "trials.jsonl")] == [0, 1, 2]


def test_the_journal_storage_appends_without_fsync_and_reads_back(tmp_path, monkeypatch):
    import optuna

    storage = make_storage("journal", str(tmp_path))
    assert isinstance(storage._backend, UnsyncedJournalFileBackend)
    synced = []
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd))
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = optuna.create_study(study_name="s", storage=storage, direction="maximize")
    for v in (0.1, 0.7, 0.3):
        trial = study.ask()
        trial.suggest_float("x", 0.0, 1.0)
        study.tell(trial, v)
    assert not synced
    # the file is Optuna's own journal format: a plain JournalFileBackend reads it back
    plain = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(
        str(tmp_path / "optuna_journal.log")))
    again = optuna.load_study(study_name="s", storage=plain)
    assert [t.value for t in again.trials] == [0.1, 0.7, 0.3] and again.best_value == 0.7


def test_report_leaves_out_the_importances_when_asked(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    with open(run / "trials.jsonl", "w") as fh:
        for n in range(8):
            fh.write(json.dumps(_row(n)) + "\n")
    page = open(write_report(str(run), heatmap=False, importances=False), encoding="utf-8").read()
    assert "Parameter importances" not in page and "Optimisation history" in page
