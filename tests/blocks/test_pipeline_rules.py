"""The pipelines' consistency rules and bad input, refused before any work."""

import numpy as np
import pytest

from arlo_dag import (
    ArloTypeError,
    ArloValueError,
    CapabilityError,
    DiscountedReward,
    Integer,
    OfflineRLPipeline,
    OnlineRLPipeline,
    PipelineConsistencyError,
    Real,
    SomeSpecificMetric,
)
from stages import (
    LQG,
    BaseCarOnHill,
    DataGenerationRandomUniformPolicy,
    DataPreparationIdentity,
    FeatureEngineeringIdentity,
    ModelGenerationMushroomOfflineFQI,
)
from tests.conftest import make_small_offline_pipeline, small_fqi_params

M = DiscountedReward(obj_name="dr", n_episodes=2, batch=True)


def gen(name="gen"):
    return DataGenerationRandomUniformPolicy(eval_metric=M, obj_name=name, algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=100, obj_name="n")})


def fqi(name="fqi"):
    return ModelGenerationMushroomOfflineFQI(eval_metric=M, obj_name=name, algo_params=small_fqi_params())


def coh():
    return BaseCarOnHill(obj_name="c", verbosity=0)


@pytest.mark.parametrize("blocks, match", [
    (lambda: [], "empty"),
    (lambda: [fqi(), gen()], "order"),
    (lambda: [gen("a"), gen("b"), fqi()], "2 DataGeneration"),
    (lambda: [gen(), fqi("a"), fqi("b")], "2 ModelGeneration"),
    (lambda: [gen(), FeatureEngineeringIdentity(eval_metric=M, obj_name="fe"),
              DataPreparationIdentity(eval_metric=M, obj_name="dp"), fqi()], "order"),
    (lambda: [gen(), DataPreparationIdentity(eval_metric=M, obj_name="gen"), fqi()], "unique"),
    (lambda: [gen(), M], "not a DataGeneration"),
])
def test_offline_rules(blocks, match, tmp_path):
    pipe = OfflineRLPipeline(list_of_block_objects=blocks(), eval_metric=M, obj_name="p")
    with pytest.raises(PipelineConsistencyError, match=match):
        pipe.learn(env=coh(), store=str(tmp_path))
    assert not (tmp_path / "entries").exists()  # nothing ran


@pytest.mark.slow
def test_data_generation_iff_no_train_data(tmp_path):
    data = gen().learn(env=coh(), store=str(tmp_path)).train_data
    with pytest.raises(PipelineConsistencyError, match="nothing to generate"):
        OfflineRLPipeline([gen(), fqi()], eval_metric=M, obj_name="p").learn(train_data=data, env=coh())
    with pytest.raises(PipelineConsistencyError, match="no DataGeneration"):
        OfflineRLPipeline([fqi()], eval_metric=M, obj_name="p").learn(env=coh())
    out = OfflineRLPipeline([fqi()], eval_metric=M, obj_name="p").learn(train_data=data, env=coh(),
                                                                         store=str(tmp_path), progress=False)
    assert out.policy_eval is not None


def test_online_pipeline_refuses_offline_blocks():
    pipe = OnlineRLPipeline([DataPreparationIdentity(eval_metric=M, obj_name="dp")], eval_metric=M, obj_name="p")
    with pytest.raises(PipelineConsistencyError, match="offline only"):
        pipe.learn(env=coh())


def test_block_that_does_not_fit_the_spaces_is_refused(tmp_path):
    lqg = LQG(obj_name="lqg", verbosity=0)  # Box actions
    pipe = OfflineRLPipeline([gen(), fqi()], eval_metric=M, obj_name="p")
    with pytest.raises(CapabilityError, match="fqi.*Box action"):
        pipe.learn(env=lqg, store=str(tmp_path))
    assert not (tmp_path / "entries").exists()


def test_wrong_argument_types():
    with pytest.raises(ArloTypeError, match="eval_metric"):
        ModelGenerationMushroomOfflineFQI(eval_metric="dr", obj_name="f")
    with pytest.raises(ArloTypeError, match="HyperParameter"):
        fqi().set_params({"n_iterations": 3})
    with pytest.raises(ArloTypeError, match="env"):
        make_small_offline_pipeline().learn(env="CarOnHill")
    with pytest.raises(ValueError, match="regressor_type"):
        ModelGenerationMushroomOfflineFQI(eval_metric=M, obj_name="f", regressor_type="tree")


@pytest.mark.parametrize("n_samples", [0, -1])
def test_random_data_generation_refuses_a_bad_n_samples_before_work(n_samples):
    block = DataGenerationRandomUniformPolicy(eval_metric=M, obj_name="gen", algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples, obj_name="n")})
    with pytest.raises(ArloValueError, match="'gen'.*'n_samples' must be an int >= 1"):
        block.learn(env=coh(), store=False)
    pipe = OfflineRLPipeline([block, fqi()], eval_metric=M, obj_name="p", verbosity=0)
    with pytest.raises(ArloValueError, match="'n_samples'"):
        pipe.learn(env=coh(), store=False, progress=False)


def test_metric_needing_env_without_env_is_refused(tmp_path):
    data = gen().learn(env=coh(), store=str(tmp_path)).train_data
    with pytest.raises(ValueError, match="needs an environment"):
        OfflineRLPipeline([fqi()], eval_metric=M, obj_name="p").learn(train_data=data, store=str(tmp_path))


def test_flat_params_across_blocks_round_trip():
    pipe = make_small_offline_pipeline()
    params = pipe.get_params()
    assert "fqi.n_estimators" in params and "gen.n_samples" in params
    assert params["fqi.n_estimators"].block_owner_flag == 3
    params["fqi.n_estimators"] = params["fqi.n_estimators"].with_value(9)
    pipe.set_params(params)
    assert pipe.list_of_block_objects[3].algo_params["n_estimators"].current_actual_value == 9
    assert "prep" not in {k.split(".")[0] for k in params}  # identity blocks are not parametrised


def test_lqg_optimal_gain_beats_zero_policy():
    env = LQG(obj_name="lqg", A=np.eye(2), B=np.eye(2), Q=np.eye(2), R=np.eye(2), max_pos=2, max_action=2,
              env_noise=0.01 * np.eye(2), controller_noise=0.01 * np.eye(2), horizon=20, verbosity=0)
    K = env.get_optimal_K()
    assert K.shape == (2, 2)

    def ret(gain, seed=0):
        env.set_local_prng(seed)
        s, total = env.reset(), 0.0
        for t in range(env.horizon):
            s, r, _, _ = env.step(gain @ s)
            total += env.gamma ** t * r
        return total

    assert np.mean([ret(K, s) for s in range(20)]) > np.mean([ret(np.zeros((2, 2)), s) for s in range(20)])


def test_some_specific_metric_skips_evaluation(tmp_path):
    ph = SomeSpecificMetric(obj_name="none")
    data = gen().learn(env=coh(), store=str(tmp_path)).train_data
    block = ModelGenerationMushroomOfflineFQI(eval_metric=ph, obj_name="f", algo_params=small_fqi_params())
    out = block.learn(train_data=data, store=str(tmp_path))
    assert out.policy is not None and out.policy_eval is None
    with pytest.raises(ValueError, match="outside"):
        Real(hp_name="x", current_actual_value=3.0, obj_name="x", range_of_values=[0, 1])
