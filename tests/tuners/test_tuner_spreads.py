"""The interquartile mean over seeds and its bootstrap interval (arlo_dag.tuners.spreads), checked against a
direct computation, and where a tuning shows them: the trial table, summary.json's held-out re-evaluation and
the report."""

import json
import math
import os

import numpy as np
import pytest
from scipy.stats import trim_mean

from arlo_dag.tuners.spreads import iqm, iqm_with_ci


def _direct_percentile_bootstrap(x, n_resamples, rng, confidence=0.95):
    idx = rng.integers(0, len(x), size=(n_resamples, len(x)))
    stats = trim_mean(x[idx], 0.25, axis=1)
    tail = (1 - confidence) / 2 * 100
    return np.percentile(stats, [tail, 100 - tail])


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(range(1, 9)) == 4.5  # 3, 4, 5, 6
    assert iqm([1.0, 2.0, 3.0, 4.0, 100.0]) == 3.0  # one outlier seed cut off: 2, 3, 4
    assert iqm([7.0, float("nan")]) == 7.0 and math.isnan(iqm([]))


def test_the_interval_matches_a_direct_bootstrap_on_known_data():
    x = np.array([0.12, 0.35, 0.41, 0.44, 0.47, 0.52, 0.55, 0.61, 0.70, 0.98])
    got = iqm_with_ci(x)
    assert got["iqm"] == pytest.approx(trim_mean(x, 0.25)) and got["n"] == 10
    low, high = _direct_percentile_bootstrap(x, 200_000, np.random.default_rng(123))
    assert got["ci_low"] == pytest.approx(low, abs=0.01) and got["ci_high"] == pytest.approx(high, abs=0.01)
    assert got["ci_low"] < got["iqm"] < got["ci_high"]
    assert iqm_with_ci(x) == got  # seeded: the same on every call
    wider = iqm_with_ci(x, confidence=0.99)
    assert wider["ci_low"] <= got["ci_low"] and wider["ci_high"] >= got["ci_high"]


def test_one_seed_or_equal_scores_give_the_value_itself_and_bad_settings_are_named():
    assert iqm_with_ci([0.3]) == {"iqm": 0.3, "n": 1, "confidence": 0.95, "ci_low": 0.3, "ci_high": 0.3,
                                  "method": "exact"}
    assert iqm_with_ci([2.0, 2.0, 2.0])["ci_high"] == 2.0
    with pytest.raises(ValueError, match="confidence"):
        iqm_with_ci([1.0, 2.0], confidence=95)
    with pytest.raises(ValueError, match="n_resamples"):
        iqm_with_ci([1.0, 2.0], n_resamples=0)


@pytest.mark.slow
def test_a_multi_seed_tuning_shows_the_iqm_and_its_interval(tmp_path):
    from arlo_dag import LoadSameEnv, TunerOptuna
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

    metric = car_on_hill_metric(2)
    pipe = tunable_offline_pipeline(metric, n_samples=200, n_iterations=(2, 1, 3), n_estimators=(3, 2, 4))
    run = str(tmp_path / "run")
    tuner = TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="spreads",
                        n_trials=2, n_seeds=3, n_holdout_seeds=3, run_dir=run, verbosity=0, progress=False,
                        create_heatmap=False, sampler="RANDOM")
    tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))
    df = tuner.trials_dataframe()
    for _, row in df.iterrows():
        spread = iqm_with_ci(row["per_seed_evals"])
        assert (row["eval_iqm"], row["eval_ci_low"], row["eval_ci_high"]) == (spread["iqm"], spread["ci_low"],
                                                                             spread["ci_high"])
    with open(os.path.join(run, "summary.json")) as fh:
        holdout = json.load(fh)["holdout"]
    spread = iqm_with_ci(holdout["per_seed_evals"])
    assert holdout["eval_iqm"] == spread["iqm"] and holdout["eval_ci"] == [spread["ci_low"], spread["ci_high"]]
    with open(os.path.join(run, "report.html")) as fh:
        page = fh.read()
    assert "held-out score, IQM" in page and "95% CI" in page
    assert "performance profile of the best configuration across seeds" in page


def test_the_performance_profile_is_the_fraction_of_runs_above_each_score():
    from arlo_dag.tuners.plots import performance_profile_figure

    fig, notes = performance_profile_figure({"per_seed_evals": [0.0, 1.0, 2.0, 3.0]})
    [curve] = fig.data
    assert curve.y[0] == 0.75 and curve.y[-1] == 0.0  # above the lowest score: 3 of 4; above the highest: none
    assert "IQM 1.5" in notes[0]
    fig, notes = performance_profile_figure({"per_seed_evals": [0.5]})
    assert fig is None and "two seeds" in notes[0]


@pytest.mark.slow
def test_the_iqm_as_the_objective(tmp_path):
    from arlo_dag import LoadSameEnv, TunerOptuna
    from arlo_dag.core.errors import ArloValueError
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

    metric = car_on_hill_metric(2)
    pipe = tunable_offline_pipeline(metric, n_samples=200, n_iterations=(2, 1, 3), n_estimators=(3, 2, 4))
    common = dict(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="iqm_obj",
                  n_trials=3, n_seeds=4, n_holdout_seeds=0, verbosity=0, progress=False, create_heatmap=False,
                  sampler="RANDOM")
    with pytest.raises(ArloValueError, match="objective"):
        TunerOptuna(objective="median", run_dir=str(tmp_path / "bad"), **common)
    tuner = TunerOptuna(objective="iqm", run_dir=str(tmp_path / "run"), **common)
    _, best_eval = tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))
    df = tuner.trials_dataframe()
    told = {t.number: t.value for t in tuner.study.get_trials(deepcopy=False)}
    for _, row in df.iterrows():
        assert told[row["trial"]] == iqm(row["per_seed_evals"]) == row["eval_iqm"]
    assert best_eval == df.eval_iqm.max()
