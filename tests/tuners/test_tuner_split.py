"""The tuner split by job: the strategy protocol, the driver's scheduling (one trial per
worker, longest first, duplicates once), the ledger's table (trial order, list columns, one naming),
the studies of both tuners, the run directory, progress and verbosity.

The block is a cheap custom one whose score depends only on its hyper-parameters; the scheduling
tests replace the trial pool by a simulated cluster (trials run at once, finish in simulated time).
"""

import json
import os
import re

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import arlo_dag.tuners.base as tuner_base
from arlo_dag import Integer, LoadSameEnv, TunerGenetic, TunerOptuna, load_tuning
from arlo_dag.tuners.strategy import Candidate, SearchStrategy, estimate_costs
from arlo_dag.tuners.studies import make_storage
from pipelines.tune_problems import car_on_hill_env
from tests.helpers.score_toys import ScoreBlock as _ScoreBlock
from tests.helpers.score_toys import ScoreMetric as _ScoreMetric


def _block(k_range=(1, 9)):
    params = _ScoreBlock(eval_metric=_ScoreMetric(obj_name="score"), obj_name="sb").default_algo_params()
    params["k"] = Integer(hp_name="k", current_actual_value=k_range[0], range_of_values=list(k_range),
                          to_mutate=True, obj_name="k")
    return _ScoreBlock(eval_metric=_ScoreMetric(obj_name="score"), obj_name="sb", algo_params=params)


def _tuner(cls, tmp_path, name="t", block=None, **kw):
    metric = _ScoreMetric(obj_name="score")
    kw = {"progress": False, "verbosity": 0, "n_holdout_seeds": 0, "create_heatmap": False,
          "run_dir": str(tmp_path / name), **kw}
    return cls(block_to_opt=block or _block(), eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name=name, **kw)


def _tune(tuner, **kw):
    return tuner.tune(env=car_on_hill_env(), store=False, **kw)


class _SimulatedPool:
    """A cluster of ``n_slots`` workers in simulated time: a trial runs at once (in this process) and
    finishes ``k`` time units after it started (its ``seconds``), ``k`` being its hyper-parameter."""

    def __init__(self, executor, n_slots):
        self.n_slots, self.clock, self.running, self.submitted, self.max_in_flight = n_slots, 0.0, [], [], 0
        self.idle_while_waiting = 0

    def share(self, obj):
        return obj

    def submit(self, tag, fn, *args):
        k = args[1].get_params()["k"].current_actual_value
        res = fn(*args)
        res.seconds = float(k)  # what the driver's estimates learn from
        self.running.append((self.clock + k, tag, res))
        self.submitted.append((tag, k))
        self.max_in_flight = max(self.max_in_flight, len(self.running))

    def __len__(self):
        return len(self.running)

    def next_done(self, failed=None):
        self.running.sort(key=lambda x: (x[0], x[1]))
        end, tag, res = self.running.pop(0)
        self.clock = end
        return tag, res


@pytest.fixture
def simulated(monkeypatch):
    """Make the tuners' trial pool a simulated cluster of n workers; returns the list of pools made."""
    pools = []

    def install(n_slots):
        def make(executor):
            pools.append(_SimulatedPool(executor, n_slots))
            return pools[-1]
        monkeypatch.setattr(tuner_base, "TrialPool", make)
        return pools
    return install


# -- the protocol ----------------------------------------------------------------------------------------
class _ListStrategy(SearchStrategy):
    """Asks for the given k values, two at a time."""

    def __init__(self, tuner, ks):
        self.tuner, self.ks, self.told, self.expected_trials = tuner, list(ks), [], len(ks)
        self.next = 0

    def ask(self, n_free):
        out = []
        hps = self.tuner.tuned_hyperparameters()
        while self.next < len(self.ks) and len(out) < min(2, n_free):
            out.append(Candidate(number=self.next, hps={"k": hps["k"].with_value(self.ks[self.next]),
                                                        "c": hps["c"]}))
            self.next += 1
        return out

    def tell(self, candidate, result):
        self.told.append((candidate.number, result.eval_mean))

    def is_done(self):
        return self.next >= len(self.ks)


class _ListTuner(TunerOptuna):
    """A tuner with its own strategy: the protocol is all a strategy needs."""

    ks = (3, 5, 3, 7, 5)

    def _make_strategy(self):
        self.strategy = _ListStrategy(self, self.ks)
        return self.strategy


@pytest.mark.slow
def test_a_custom_strategy_duplicates_are_evaluated_once(tmp_path, simulated):
    pools = simulated(3)
    tuner = _tuner(_ListTuner, tmp_path)
    best, best_eval = _tune(tuner)
    assert best_eval == 7.0 and best.get_params()["k"].current_actual_value == 7
    assert sorted(tuner.strategy.told) == [(0, 3.0), (1, 5.0), (2, 3.0), (3, 7.0), (4, 5.0)]  # each told once
    assert sorted(k for _, k in pools[0].submitted) == [3, 5, 7]  # the two repeats did not run
    df = pd.read_parquet(tmp_path / "t" / "trials.parquet")
    assert list(df.trial) == [0, 1, 2, 3, 4]  # trial order, not completion order
    assert list(df.duplicate_of.fillna(-1).astype(int)) == [-1, -1, 0, -1, 1]
    assert (df[df.duplicate_of.notna()].worker_seconds == 0).all()
    assert tuner.n_trials_run == 5 and tuner.n_evaluations_run == 3
    assert tuner.summary()["n_duplicates"] == 2


# -- scheduling ------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_genetic_keeps_every_worker_busy_longest_first(tmp_path, simulated):
    pools = simulated(2)
    tuner = _tuner(TunerGenetic, tmp_path, block=_block((1, 9)), n_agents=6, n_generations=3,
                   tuning_mode="no_elitism", prob_point_mutation=1.0, seeder=3)
    _tune(tuner)
    pool = pools[0]
    assert pool.max_in_flight == 2  # never more trials in flight than workers
    df = tuner.trials_dataframe()
    ran = df[df.duplicate_of.isna()]
    # within each generation the trials were submitted by decreasing k (the budget, then the fitted time)
    order = {tag: i for i, (tag, _) in enumerate(pool.submitted)}
    for _, gen in ran.groupby("generation"):
        ks = [int(k) for _, k in sorted(zip(gen.trial.map(order), gen["param:sb.k"]))]
        assert ks == sorted(ks, reverse=True)
    # duplicates (same k and c) ran once: rows and the study hold them all
    assert len(pool.submitted) == len(ran) == tuner.n_evaluations_run < len(df) == 18
    for _, row in df[df.duplicate_of.notna()].iterrows():
        first = df[df.trial == row.duplicate_of].iloc[0]
        assert (first["param:sb.k"], first["param:sb.c"], first.eval_mean) == \
            (row["param:sb.k"], row["param:sb.c"], row.eval_mean)


def test_longest_first_estimates():
    block = _block()
    hps = block.get_params()

    def cand(k):
        return Candidate(number=k, hps={"k": hps["k"].with_value(k), "c": hps["c"]})

    batch = [cand(k) for k in (2, 9, 4)]
    assert np.argsort(estimate_costs(batch, [])).tolist() == [0, 2, 1]  # the budget: larger k is longer
    history = [({"k": hps["k"].with_value(k), "c": hps["c"]}, 10.0 / k) for k in (1, 3, 6, 8)]  # k shortens it
    assert np.argsort(estimate_costs(batch, history)).tolist() == [1, 2, 0]


@pytest.mark.slow
def test_optuna_keeps_one_trial_per_worker_in_flight(tmp_path, simulated):
    pools = simulated(3)
    tuner = _tuner(TunerOptuna, tmp_path, block=_block((1, 2)), n_trials=7, sampler="TPE")
    _tune(tuner)
    assert pools[0].max_in_flight == 3
    assert len(tuner.trial_rows) == 7 and tuner.optuna_object_sampler is not None
    assert [t.state.name for t in tuner.study.trials] == ["COMPLETE"] * 7
    # 7 trials in a space of 4 configurations: the repeats ran once, the study says which they repeat
    dups = {r["trial"]: r["duplicate_of"] for r in tuner.trial_rows if r["duplicate_of"] is not None}
    assert len(dups) >= 3 and len(pools[0].submitted) == 7 - len(dups)
    assert {t.number: t.user_attrs["duplicate_of"] for t in tuner.study.trials if "duplicate_of" in t.user_attrs} \
        == dups


# -- the table and the studies ---------------------------------------------------------------------------
@pytest.mark.slow
def test_one_table_layout_for_both_tuners(tmp_path):
    opt = _tuner(TunerOptuna, tmp_path, name="opt", n_trials=4, sampler="RANDOM", n_seeds=2)
    gen = _tuner(TunerGenetic, tmp_path, name="gen", n_agents=3, n_generations=2, n_seeds=2)
    _tune(opt)
    _tune(gen)
    cols = {}
    for name in ("opt", "gen"):
        table = pq.read_table(tmp_path / name / "trials.parquet")
        for col in ("seeds", "per_seed_evals", "stages_run"):
            assert str(table.schema.field(col).type).startswith("list<"), (name, col)
        df = table.to_pandas()
        assert list(df.trial) == sorted(df.trial)
        assert all(len(s) == 2 for s in df.seeds)
        csv = pd.read_csv(tmp_path / name / "trials.csv")
        assert json.loads(csv.seeds[0]) == list(df.seeds[0])  # CSV: JSON text
        cols[name] = {c for c in df.columns if c.startswith("param")}
    assert cols["opt"] == cols["gen"] == {"param:sb.k", "param:sb.c", "param_index:sb.c"}
    problem = json.load(open(tmp_path / "gen" / "problem.json"))
    assert {"param:sb.k", "param:sb.c"} <= set(problem["parts"])
    os.remove(tmp_path / "gen" / "trials.jsonl")  # load_tuning from the parquet alone: lists stay lists
    run = load_tuning(str(tmp_path / "gen"))
    assert run.trials.seeds.map(len).eq(2).all() and set(run.params[0]) == {"sb.k", "sb.c"}


@pytest.mark.slow
def test_the_genetic_trials_are_an_optuna_study_named_after_the_metric(tmp_path):
    import optuna

    gen = _tuner(TunerGenetic, tmp_path, name="gen", n_agents=3, n_generations=2)
    _tune(gen)
    study = optuna.load_study(study_name=gen.study_name, storage=make_storage("journal", gen.run_dir))
    assert study.metric_names == ["score"]
    rows = {r["trial"]: r for r in gen.trial_rows}
    assert sorted(t.user_attrs["arlo_trial"] for t in study.trials) == sorted(rows)
    for t in study.trials:
        row = rows[t.user_attrs["arlo_trial"]]
        assert (t.user_attrs["generation"], t.user_attrs["agent"]) == (row["generation"], row["agent"])
        assert t.value == row["eval_mean"] and t.params["sb.k"] == row["param:sb.k"]
    # a resume adds nothing twice
    again = _tuner(TunerGenetic, tmp_path, name="gen", n_agents=3, n_generations=3)
    _tune(again)
    study = optuna.load_study(study_name=gen.study_name, storage=make_storage("journal", gen.run_dir))
    assert sorted(t.user_attrs["arlo_trial"] for t in study.trials) == [r["trial"] for r in again.trial_rows]

    opt = _tuner(TunerOptuna, tmp_path, name="opt", n_trials=2, sampler="RANDOM")
    _tune(opt)
    assert opt.study.metric_names == ["score"] and set(opt.study.trials[0].params) == {"sb.k", "sb.c"}


@pytest.mark.slow
def test_sqlite_storage_has_a_busy_timeout_and_resumes(tmp_path):
    from optuna.storages import RDBStorage

    storage = make_storage("sqlite", str(tmp_path))
    assert isinstance(storage, RDBStorage)
    first = _tuner(TunerOptuna, tmp_path, name="sq", n_trials=2, sampler="RANDOM", storage="sqlite")
    _tune(first)
    more = _tuner(TunerOptuna, tmp_path, name="sq", n_trials=4, sampler="RANDOM", storage="sqlite")
    _tune(more)
    assert more.n_trials_run == 2 and len(more.study.trials) == 4
    assert os.path.exists(tmp_path / "sq" / "optuna.db")


# -- the run directory, progress and verbosity -----------------------------------------------------------
def test_tune_run_dir_holds_the_tuner_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    tuner = TunerOptuna(block_to_opt=_block(), eval_metric=_ScoreMetric(obj_name="score"),
                        input_loader=LoadSameEnv("e"), obj_name="inside", n_trials=2, sampler="RANDOM",
                        n_holdout_seeds=0, create_heatmap=False, progress=False, verbosity=0)
    _tune(tuner, run_dir=str(tmp_path / "runs" / "r1"))
    assert tuner.run_dir == str(tmp_path / "runs" / "r1" / "inside")
    assert {"trials.parquet", "summary.json", "problem.json", "optuna_journal.log"} <= set(os.listdir(tuner.run_dir))
    assert not os.path.exists(tmp_path / "arlo_runs")  # nothing beside the run's directory
    assert tuner.summary()["run_dir"] == tuner.run_dir


@pytest.mark.slow
def test_progress_and_verbosity_are_honoured(tmp_path, capsys):
    quiet = _tuner(TunerGenetic, tmp_path, name="q", n_agents=2, n_generations=2, progress=True, verbosity=3)
    quiet.progress = False        # as the CLI's --no-progress sets it
    quiet.verbosity = 0           # as the CLI's --verbosity 0 sets it
    _tune(quiet)
    out = capsys.readouterr()
    assert out.out == "" and "trial" not in out.err
    shown = _tuner(TunerOptuna, tmp_path, name="s", n_trials=3, sampler="RANDOM", progress=True, verbosity=1)
    _tune(shown)
    err = capsys.readouterr().err
    assert "3/3" in err
    # the bar starts before the first trial: no rate of thousands of trials per second
    rates = [float(r) for r in re.findall(r"([\d.]+)trial/s", err)]
    assert all(r < 1000 for r in rates), rates
