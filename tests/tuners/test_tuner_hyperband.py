"""Multi-fidelity tuning of offline blocks: Hyperband whose promotions continue (arlo_dag.tuners.hyperband: the
schedule, the promotions, the iterations a promoted configuration fits), and FQI reporting each iteration to an
Optuna pruner."""

import pytest

from arlo_dag import LoadSameEnv, TunerOptuna
from arlo_dag.core.errors import ArloValueError
from arlo_dag.tuners.hyperband import brackets
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline


def test_the_schedule_is_hyperbands():
    assert brackets(1, 27, 3) == [[(27, 1), (9, 3), (3, 9), (1, 27)], [(12, 3), (4, 9), (1, 27)],
                                  [(6, 9), (2, 27)], [(4, 27)]]
    assert brackets(1, 4, 2) == [[(4, 1), (2, 2), (1, 4)], [(3, 2), (1, 4)], [(3, 4)]]
    with pytest.raises(ArloValueError, match="eta"):
        brackets(1, 27, 1)
    with pytest.raises(ArloValueError, match="range"):
        brackets(5, 5, 3)


def _tuner(tmp_path, **kw):
    metric = car_on_hill_metric(2)
    pipe = tunable_offline_pipeline(metric, n_samples=300, n_iterations=(1, 1, 4), n_estimators=(3, 2, 5),
                                    min_samples_split=(2, 2, 8))
    return TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="hb",
                       n_holdout_seeds=0, run_dir=str(tmp_path / "run"), verbosity=0, progress=False,
                       create_heatmap=False, sampler="RANDOM", **kw)


@pytest.mark.slow
def test_promotions_continue_from_the_lower_rung(tmp_path, monkeypatch):
    from arlo_dag.engine import continuation

    monkeypatch.setenv("ARLO_DAG_POINT_EVERY", "1")  # every point stored: the count below is exact
    tuner = _tuner(tmp_path, strategy="hyperband", eta=2)
    before = continuation.points_offered()
    tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))
    fitted = continuation.points_offered() - before
    df = tuner.trials_dataframe()
    assert len(df) == 4 + 2 + 1 + 3 + 1 + 3 and set(df.status) == {"complete"}
    assert list(df.groupby(["bracket", "rung"]).size()) == [4, 2, 1, 3, 1, 3]
    assert (df["param:fqi.n_iterations"] == df["budget"]).all()
    others = [c for c in df.columns if c.startswith("param:") and c != "param:fqi.n_iterations"]
    for (bracket, rung), group in df.groupby(["bracket", "rung"]):
        if rung == 0:
            continue
        lower = df[(df.bracket == bracket) & (df.rung == rung - 1)].sort_values(["eval_mean", "trial"],
                                                                            ascending=[False, True])
        best = {tuple(r) for r in lower.head(len(group))[others].values}
        assert {tuple(r) for r in group[others].values} == best  # the best of the rung below, promoted
    restarts = int(df.budget.sum())  # every evaluation from scratch
    largest = int(df.groupby(others).budget.max().sum())  # each configuration's largest budget, once
    assert fitted <= largest < restarts, (fitted, largest, restarts)


def test_hyperband_needs_a_tuned_budget_and_no_pruner(tmp_path):
    with pytest.raises(ArloValueError, match="strategy"):
        _tuner(tmp_path, strategy="asha")
    with pytest.raises(ArloValueError, match="pruner"):
        _tuner(tmp_path, strategy="hyperband", pruner="median")
    tuner = _tuner(tmp_path, strategy="hyperband")
    tuner.block_to_opt.list_of_block_objects[1].algo_params["n_iterations"].to_mutate = False
    with pytest.raises(ArloValueError, match="declared budget"):
        tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))


@pytest.mark.slow
def test_fqi_reports_each_iteration_to_the_pruner(tmp_path):
    import optuna

    metric = car_on_hill_metric(2)
    pipe = tunable_offline_pipeline(metric, n_samples=300, n_iterations=(3, 2, 4), n_estimators=(3, 2, 5),
                                    min_samples_split=(2, 2, 8))
    tuner = TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="pr",
                        n_trials=4, n_holdout_seeds=0, run_dir=str(tmp_path / "run"), verbosity=0, progress=False,
                        create_heatmap=False, sampler="RANDOM", pruner="median")
    tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))
    trials = tuner.study.get_trials(deepcopy=False)
    assert len(trials) == 4
    for t in trials:
        n = t.params["fqi.n_iterations"]
        if t.state == optuna.trial.TrialState.COMPLETE:
            assert sorted(t.intermediate_values) == list(range(1, n + 1))  # one report per FQI iteration
        else:
            assert t.state == optuna.trial.TrialState.PRUNED and max(t.intermediate_values) < n
