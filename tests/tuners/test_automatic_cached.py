"""AutoModelGeneration inside a pipeline is cached like any other block."""



import pytest

from arlo_dag import (
    AutoModelGeneration,
    LoadUniformSubSampleWithReplacementAndEnv,
    OfflineRLPipeline,
    TunerOptuna,
)
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_fqi, tunable_offline_pipeline


# -- AutoModelGeneration is cached in a pipeline ----------------------------------------------------------
def _auto_pipeline(tmp_path, n_trials=2):
    metric = car_on_hill_metric(2)
    gen = tunable_offline_pipeline(metric, n_samples=200).list_of_block_objects[0]
    loader = LoadUniformSubSampleWithReplacementAndEnv("sub", single_split_length=150)
    tuner = TunerOptuna(block_to_opt=tunable_fqi(metric, name="f", n_iterations=(2, 1, 3)), eval_metric=metric,
                        input_loader=loader, obj_name="t", n_trials=n_trials, n_holdout_seeds=0, sampler="RANDOM",
                        run_dir=str(tmp_path / "runs" / "t"), verbosity=0, progress=False, create_heatmap=False)
    auto = AutoModelGeneration(eval_metric=metric, obj_name="auto", tuner_blocks_dict={"t": tuner}, verbosity=0)
    return OfflineRLPipeline(list_of_block_objects=[gen, auto], eval_metric=metric, obj_name="p", verbosity=0)


@pytest.mark.slow
def test_auto_model_generation_in_a_pipeline_is_cached(tmp_path):
    store = str(tmp_path / "store")
    first = _auto_pipeline(tmp_path)
    out1 = first.learn(env=car_on_hill_env(), store=store, progress=False)
    recs1 = {r.name: r for r in first.last_run.records}
    auto1 = next(r for n, r in recs1.items() if n.endswith("auto"))
    assert auto1.status == "miss" and not auto1.reason  # keyed, not 'uncached'
    again = _auto_pipeline(tmp_path)
    out2 = again.learn(env=car_on_hill_env(), store=store, progress=False)
    assert [r.status for r in again.last_run.records] == ["hit"] * len(again.last_run.records)
    assert out2.policy_eval["eval_mean"] == out1.policy_eval["eval_mean"]
    # a tuner that would give another result is another key
    changed = _auto_pipeline(tmp_path, n_trials=3)
    changed.learn(env=car_on_hill_env(), store=store, progress=False)
    statuses = {r.name: r.status for r in changed.last_run.records}
    assert [s for n, s in statuses.items() if n.endswith("auto")] == ["miss"]
    assert [s for n, s in statuses.items() if n.endswith("random_data")] == ["hit"]
