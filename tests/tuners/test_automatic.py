"""Automatic blocks: AutoModelGeneration (and its default tuner dictionary), AutoFeatureEngineering, AutoRLPipeline."""

import pytest

from arlo_dag import (
    ArloValueError,
    AutoFeatureEngineering,
    AutoModelGeneration,
    AutoRLPipeline,
    BlockOutput,
    Capabilities,
    FeatureEngineering,
    LoadSameEnv,
    LoadSameTrainData,
    LoadUniformSubSampleWithReplacement,
    LoadUniformSubSampleWithReplacementAndEnv,
    PipelineConsistencyError,
    Real,
    SerialExecutor,
    TunerOptuna,
    stage,
)
from arlo_dag.blocks.kinds import ModelGeneration
from arlo_dag.tuners import automatic_model_generation_default
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_fqi, tunable_offline_pipeline


def _opt(block, metric, loader, name, tmp_path, n_trials=2):
    return TunerOptuna(block_to_opt=block, eval_metric=metric, input_loader=loader, obj_name=name, n_trials=n_trials,
                       n_holdout_seeds=0, run_dir=str(tmp_path / name), verbosity=0, progress=False,
                       create_heatmap=False)


@pytest.fixture(scope="module")
def data():
    metric = car_on_hill_metric(3)
    gen = tunable_offline_pipeline(metric, n_samples=300).list_of_block_objects[0]
    return gen.learn(env=car_on_hill_env(), store=False, executor=SerialExecutor(progress=False)).train_data


@pytest.mark.slow
def test_auto_model_generation_picks_the_best_and_skips_misfits(tmp_path, data):
    metric = car_on_hill_metric(3)
    loader = LoadUniformSubSampleWithReplacementAndEnv("sub", single_split_length=250)
    tuners = {"small": _opt(tunable_fqi(metric, name="small", n_iterations=(2, 1, 3)), metric, loader, "small", tmp_path),
              "big": _opt(tunable_fqi(metric, name="big", n_iterations=(6, 4, 8)), metric, loader, "big", tmp_path),
              "inconsistent": _opt(tunable_fqi(metric, name="x"), metric, LoadSameTrainData("d"), "x", tmp_path)}
    auto = AutoModelGeneration(eval_metric=metric, obj_name="auto", tuner_blocks_dict=tuners, verbosity=1)
    assert auto.is_parametrised is False and isinstance(auto, ModelGeneration)
    out = auto.learn(train_data=data, env=car_on_hill_env(), store=str(tmp_path / "store"))
    assert auto.is_learn_successful and out.policy is not None and out.policy_eval is not None
    assert auto.best_tuner_name in ("small", "big")
    scores = {n: t.best_agent_eval for n, t in auto.tuner_blocks_dict.items() if t.is_tune_successful}
    assert set(scores) == {"small", "big"}  # the inconsistent one was skipped, not run
    assert auto.best_tuned_eval == max(scores.values())
    assert set(auto.get_params()) == set(tuners)


def test_default_dictionary_skips_what_does_not_exist_or_fit(capsys):
    offline = automatic_model_generation_default(env=car_on_hill_env(), online=False)
    assert list(offline) == ["offline_fqi_env"]
    tuner = offline["offline_fqi_env"]
    assert type(tuner).__name__ == "TunerGenetic" and isinstance(tuner.input_loader,
                                                                  LoadUniformSubSampleWithReplacementAndEnv)
    assert tuner.tuned_hyperparameters() and "fqi" in type(tuner.block_to_opt).__name__.lower()
    online = automatic_model_generation_default(env=car_on_hill_env(), online=True)
    assert list(online) == ["online_ppo"]
    assert isinstance(online["online_ppo"].input_loader, LoadSameEnv) and online["online_ppo"].tuned_hyperparameters()
    no_env = automatic_model_generation_default(online=False)
    assert list(no_env) == ["offline_fqi_td"]
    assert type(no_env["offline_fqi_td"].eval_metric).__name__ == "TDError"
    assert isinstance(no_env["offline_fqi_td"].input_loader, LoadUniformSubSampleWithReplacement)


def test_default_dictionary_skips_a_missing_block_with_a_log_line(monkeypatch):
    import stages

    monkeypatch.delitem(stages._WHERE, "ModelGenerationMushroomOnlinePPO")  # stages' names load lazily
    monkeypatch.delattr(stages, "ModelGenerationMushroomOnlinePPO", raising=False)
    messages = []

    class _Log:
        def info(self, msg):
            messages.append(msg)

    assert automatic_model_generation_default(env=car_on_hill_env(), online=True, logger=_Log()) == {}
    assert any("online_ppo" in m and "ModelGenerationMushroomOnlinePPO" in m for m in messages)


def test_auto_model_generation_without_fitting_tuner_returns_empty_output(tmp_path, data):
    metric = car_on_hill_metric(2)
    tuners = {"x": _opt(tunable_fqi(metric, name="x"), metric, LoadSameTrainData("d"), "x", tmp_path)}
    auto = AutoModelGeneration(eval_metric=metric, obj_name="auto", tuner_blocks_dict=tuners, verbosity=0)
    out = auto.learn(train_data=data, env=car_on_hill_env(), store=False)
    assert isinstance(out, BlockOutput) and out.policy is None and not auto.is_learn_successful


@stage(version="1")
def _noisy_identity_stage(params, data, env, seed):
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env)


class _TunableIdentityFE(FeatureEngineering):
    capabilities = Capabilities(online=True, offline=True)
    stage_function = staticmethod(_noisy_identity_stage)

    def default_algo_params(self):
        return {"scale": Real(hp_name="scale", current_actual_value=1.0, range_of_values=[0.5, 2.0], to_mutate=True,
                              obj_name=f"scale_{self.obj_name}")}


@pytest.mark.slow
def test_auto_feature_engineering(tmp_path, data):
    from arlo_dag import OfflineRLPipeline

    metric = car_on_hill_metric(2)
    fqi = tunable_fqi(metric, name="fqi", to_mutate=False)
    fqi.n_train_samples.to_mutate = False
    pipe = OfflineRLPipeline([_TunableIdentityFE(metric, "fe"), fqi], eval_metric=metric, obj_name="fe_fqi")
    tuner = _opt(pipe, metric, LoadUniformSubSampleWithReplacementAndEnv("s", 250), "fe", tmp_path, n_trials=2)
    auto = AutoFeatureEngineering(eval_metric=metric, obj_name="auto_fe", tuner_blocks_dict={"fe": tuner}, verbosity=0)
    out = auto.learn(train_data=data, env=car_on_hill_env(), store=str(tmp_path / "store"))
    assert auto.is_learn_successful and out.train_data is not None
    assert auto.block_eval == auto.tuner_blocks_dict["fe"].best_agent_eval
    with pytest.raises(ArloValueError, match="FeatureEngineering"):
        AutoFeatureEngineering(eval_metric=metric, obj_name="bad",
                               tuner_blocks_dict={"m": _opt(tunable_fqi(metric), metric, LoadSameEnv("e"), "m",
                                                            tmp_path)})


@pytest.mark.slow
def test_auto_rl_pipeline(tmp_path):
    metric = car_on_hill_metric(2)
    pipes = [tunable_offline_pipeline(metric, n_samples=300, name=n, n_iterations=it)
             for n, it in (("few", (2, 1, 3)), ("many", (5, 4, 6)))]
    tuners = {p.obj_name: _opt(p, metric, LoadSameEnv("e"), p.obj_name, tmp_path) for p in pipes}
    auto = AutoRLPipeline(eval_metric=metric, obj_name="auto_rl", online_task=False, tuner_blocks_dict=tuners,
                          verbosity=0)
    out = auto.learn(env=car_on_hill_env(), store=str(tmp_path / "store"))
    assert auto.is_learn_successful and out.policy_eval is not None
    assert auto.best_pipeline_eval == max(t.best_agent_eval for t in auto.tuner_blocks_dict.values())


def test_auto_rl_pipeline_bad_input(tmp_path):
    from arlo_dag import DiscountedReward, OfflineRLPipeline

    metric = car_on_hill_metric(2)
    good = tunable_offline_pipeline(metric, n_samples=200, name="good")
    fe_ending = OfflineRLPipeline([good.list_of_block_objects[0], _TunableIdentityFE(metric, "fe")], eval_metric=metric,
                                  obj_name="fe_ending")
    with pytest.raises(PipelineConsistencyError, match="different kinds"):
        AutoRLPipeline(eval_metric=metric, obj_name="a", tuner_blocks_dict={
            "g": _opt(good, metric, LoadSameEnv("e"), "g", tmp_path),
            "f": _opt(fe_ending, metric, LoadSameEnv("e"), "f", tmp_path)})
    other = DiscountedReward(obj_name="dr", n_episodes=7, batch=True)
    with pytest.raises(PipelineConsistencyError, match="different metrics"):
        AutoRLPipeline(eval_metric=metric, obj_name="a", tuner_blocks_dict={
            "g": _opt(good, metric, LoadSameEnv("e"), "g", tmp_path),
            "o": _opt(tunable_offline_pipeline(other, name="o"), other, LoadSameEnv("e"), "o", tmp_path)})
    frozen = tunable_offline_pipeline(metric, name="frozen")
    frozen.is_parametrised = False
    with pytest.raises(ArloValueError, match="'is_parametrised' is False"):
        AutoRLPipeline(eval_metric=metric, obj_name="a",
                       tuner_blocks_dict={"z": _opt(frozen, metric, LoadSameEnv("e"), "z", tmp_path)})
    with pytest.raises(ArloValueError, match="tuner_blocks_dict"):
        AutoRLPipeline(eval_metric=metric, obj_name="a")
