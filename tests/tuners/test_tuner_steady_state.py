"""TunerGenetic(mode='steady_state'): a new agent as soon as a worker frees, the same search whatever order the
trials finish in (for a given worker count), resume, and the generational mode left as it was."""

import types

import numpy as np
import pytest

from arlo_dag import ArloValueError, LoadSameEnv, TunerGenetic
from arlo_dag.tuners.steady_state import SteadyStateStrategy, steady_state_lag
from arlo_dag.tuners.trials import TrialResult
from pipelines.tune_problems import car_on_hill_env
from tests.helpers.score_toys import ScoreBlock, ScoreMetric


def _tuner(tmp_path, name="ss", **kw):
    metric = ScoreMetric(obj_name="score")
    kw = {"progress": False, "verbosity": 0, "n_holdout_seeds": 0, "create_heatmap": False, "n_agents": 4,
          "n_generations": 4, "prob_point_mutation": 0.7, "mode": "steady_state", **kw}
    return TunerGenetic(block_to_opt=ScoreBlock(eval_metric=metric, obj_name="score_block"), eval_metric=metric,
                        input_loader=LoadSameEnv("e"), obj_name=name, run_dir=str(tmp_path / name), **kw)


def _score(hps):
    return float(hps["k"].current_actual_value) + (1.0 if hps["c"].current_actual_value == "b" else 0.0)


def _drive(tuner, n_workers, finish_order_seed):
    """Run the steady-state search on ``n_workers`` simulated workers whose trials finish in an order drawn
    from ``finish_order_seed``; return ``(trials in order as (k, c), the number of times a free worker waited)``."""
    tuner.ledger = types.SimpleNamespace(rows=[])
    strategy = SteadyStateStrategy(tuner, n_workers)
    order = np.random.default_rng(finish_order_seed)
    in_flight, asked, waits = [], [], 0
    while not strategy.is_done() or in_flight:
        free = n_workers - len(in_flight)
        batch = strategy.ask(free) if free and not strategy.is_done() else []
        waits += bool(free and not batch and not strategy.is_done())
        in_flight.extend(batch)
        asked.extend(batch)
        done = in_flight.pop(int(order.integers(len(in_flight))))  # any trial in flight may finish next
        strategy.tell(done, TrialResult(number=done.number, status="complete", evals=[_score(done.hps)],
                                        eval_mean=_score(done.hps), seeds=[0]))
    trials = [(c.hps["k"].current_actual_value, c.hps["c"].current_actual_value) for c in asked]
    assert [c.number for c in asked] == list(range(len(asked)))
    return trials, waits


@pytest.mark.parametrize("tuning_mode", ["best_performant_elitism", "no_elitism", "pool_elitism"])
def test_the_same_seed_and_workers_give_the_same_search_whatever_finishes_first(tmp_path, tuning_mode):
    kw = {"pool_size": 2} if tuning_mode == "pool_elitism" else {}
    runs = [_drive(_tuner(tmp_path, tuning_mode=tuning_mode, n_generations=8, **kw), 3, seed) for seed in (0, 1, 2)]
    assert runs[0][0] == runs[1][0] == runs[2][0]
    assert len(runs[0][0]) == _tuner(tmp_path, tuning_mode=tuning_mode, n_generations=8, **kw)._expected_trials()
    # breeding from the finished trials finds better agents than the first mutations alone
    first, rest = runs[0][0][:steady_state_lag(3)], runs[0][0][steady_state_lag(3):]
    assert max(k + (c == "b") for k, c in rest) >= max(k + (c == "b") for k, c in first)
    other_seed = _drive(_tuner(tmp_path, tuning_mode=tuning_mode, n_generations=8, seeder=9, **kw), 3, 0)[0]
    assert other_seed != runs[0][0]


def test_a_free_worker_gets_a_new_trial_at_once_while_the_old_ones_are_done(tmp_path):
    """Trials finishing in any order: a worker waits only while a trial older than the lag still runs."""
    tuner = _tuner(tmp_path, n_generations=30)
    strategy_trials, waits = _drive(tuner, 2, 5)
    assert len(strategy_trials) == tuner._expected_trials()
    assert waits <= len(strategy_trials) // 4  # far fewer than a generation barrier's (every generation)


@pytest.mark.slow
def test_steady_state_tune_resume_and_table(tmp_path):
    tuner = _tuner(tmp_path)
    best, best_eval = tuner.tune(env=car_on_hill_env(), store=False)
    df = tuner.trials_dataframe()
    assert len(df) == tuner._expected_trials() == 13 and set(df.status) == {"complete"}
    assert list(df.generation) == [t // 4 for t in range(13)] and list(df.agent) == [t % 4 for t in range(13)]
    assert best_eval == df.eval_mean.max() and best is not None
    again = _tuner(tmp_path)
    _, best_again = again.tune(env=car_on_hill_env(), store=False)  # the same command: every trial replayed from the table
    assert best_again == best_eval and again.n_trials_run == 0
    assert list(again.trials_dataframe().eval_mean) == list(df.eval_mean)


def test_mode_is_checked_and_generational_stays_the_default(tmp_path):
    with pytest.raises(ArloValueError, match="'mode' must be one of"):
        _tuner(tmp_path, mode="async")
    plain = _tuner(tmp_path, mode="generational")
    default = TunerGenetic(block_to_opt=plain.block_to_opt, eval_metric=plain.eval_metric, input_loader=LoadSameEnv("e"),
                           obj_name="d", verbosity=0)
    assert default.mode == "generational" and "mode" not in default._sampler_settings()
    assert _tuner(tmp_path)._sampler_settings()["mode"] == "steady_state"


def test_the_genetic_mode_flag():
    from arlo_dag.app.overrides import apply_overrides
    from arlo_dag.core.errors import PipelineFileError
    from tests.app.test_cli_flags import _args, _tuner_file

    genetic = _tuner_file("genetic")
    notes = apply_overrides(genetic, _args("--genetic-mode", "steady_state"))
    assert genetic.tuner.mode == "steady_state" and any("mode = 'steady_state'" in n for n in notes)
    with pytest.raises(PipelineFileError, match="--genetic-mode.*not a genetic tuner"):
        apply_overrides(_tuner_file("optuna"), _args("--genetic-mode", "steady_state"))
    with pytest.raises(SystemExit):  # argparse refuses another value
        _args("--genetic-mode", "async")
