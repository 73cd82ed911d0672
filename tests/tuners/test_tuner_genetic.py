"""TunerGenetic on DEAP: the three tuning modes, failed trials, mutation, bad input."""

import json

import numpy as np
import pandas as pd
import pytest

from arlo_dag import ArloValueError, LoadSameEnv, TunerGenetic
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline


def _tuner(tmp_path, name, **kw):
    metric = car_on_hill_metric(3)
    pipe = tunable_offline_pipeline(metric, n_samples=300, **kw.pop("pipe_kw", {}))
    kw.setdefault("n_agents", 4)
    kw.setdefault("n_generations", 2)
    return TunerGenetic(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name=name,
                        run_dir=str(tmp_path / name), verbosity=0, progress=False, n_holdout_seeds=0,
                        create_heatmap=False, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("mode,expected", [("no_elitism", 8), ("best_performant_elitism", 7), ("pool_elitism", 8)])
def test_modes(tmp_path, mode, expected):
    kw = {"pool_size": 2} if mode == "pool_elitism" else {}
    tuner = _tuner(tmp_path, mode, tuning_mode=mode, prob_point_mutation=0.8, **kw)
    best, best_eval = tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))
    df = pd.read_csv(tmp_path / mode / "trials.csv")
    assert len(df) == expected == tuner.trial_number
    assert list(df.generation.value_counts().sort_index()) == [4, expected - 4]
    assert best_eval == pytest.approx(df.eval_mean.max())
    assert sum(json.loads(x).count("0:random_data") for x in df.stages_run) == 1
    if mode == "best_performant_elitism":  # the elite is in the last generation, not re-run
        assert tuner.population[0].fitness.values[0] == pytest.approx(df.eval_mean.max())
    if mode == "pool_elitism":  # the pool holds the truly fittest agents seen
        pool_values = sorted(ind.fitness.values[0] for ind in tuner.pool)
        assert pool_values == sorted(df.eval_mean.nlargest(2))


@pytest.mark.slow
def test_failed_trials_get_worst_fitness_and_a_fresh_first_mutation(tmp_path):
    # min_samples_split 1 is refused by scikit-learn: those trials fail and the tuning goes on
    tuner = _tuner(tmp_path, "fail", tuning_mode="no_elitism", prob_point_mutation=1.0, n_agents=4,
                   n_generations=2, pipe_kw={"min_samples_split": (2, 1, 2)}, seeder=5)
    _, best_eval = tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))
    df = pd.read_csv(tmp_path / "fail" / "trials.csv")
    failed = df[df.status == "failed"]
    assert len(failed) >= 1 and failed.error.str.contains("min_samples_split").all()
    assert tuner._worst() == -np.inf  # maximising: a failed trial ranks below every other
    assert np.isfinite(best_eval) and (df[df.status == "complete"]["param:fqi.min_samples_split"] == 2).all()
    # a failed individual is re-drawn even with prob_point_mutation 0; a healthy one is not
    tuner.prob_point_mutation = 0.0
    ind = tuner._genome()
    ind.failed = True
    before = {k: hp.current_actual_value for k, hp in ind.items() if hp.to_mutate}
    changed = False
    for _ in range(10):
        ind.failed = True
        tuner._mutate(ind)
        changed |= any(ind[k].current_actual_value != v for k, v in before.items())
    assert changed
    healthy = tuner._genome()
    tuner._mutate(healthy)
    assert {k: healthy[k].current_actual_value for k in before} == before


def test_bad_input(tmp_path):
    with pytest.raises(ArloValueError, match="must divide 'n_agents'"):
        _tuner(tmp_path, "b", tuning_mode="pool_elitism", pool_size=3, n_agents=4)
    with pytest.raises(ArloValueError, match="needs 'pool_size'"):
        _tuner(tmp_path, "b", tuning_mode="pool_elitism")
    with pytest.raises(ArloValueError, match="tuning_mode"):
        _tuner(tmp_path, "b", tuning_mode="elitism")
    with pytest.raises(ArloValueError, match="prob_point_mutation"):
        _tuner(tmp_path, "b", prob_point_mutation=1.5)
