"""Unknown algo_params keys are refused at construction with the close names, before data generation;
pass-through and declared extra keys still work."""

import pytest

from arlo_dag import (
    ArloValueError,
    Capabilities,
    Categorical,
    Integer,
    Real,
)
from arlo_dag.blocks.kinds import ModelGeneration
from pipelines.tune_problems import car_on_hill_metric, tunable_fqi
from tests.helpers.score_toys import ScoreBlock as _ScoreBlock
from tests.helpers.score_toys import score_stage as _score_stage


# -- unknown algo_params keys -----------------------------------------------------------------------------
def test_unknown_algo_params_keys_are_refused_at_construction_with_close_names():
    from stages import ModelGenerationMushroomOnlineDQN, ModelGenerationMushroomOnlineSAC

    metric = car_on_hill_metric(1)
    with pytest.raises(ArloValueError) as err:
        ModelGenerationMushroomOnlineSAC(eval_metric=metric, obj_name="sac", algo_params={
            "actor_lrr": Real(hp_name="actor_lrr", current_actual_value=1e-3, obj_name="x")})
    msg = str(err.value)
    assert "'sac'" in msg and "'actor_lrr'" in msg and "'actor_lr'" in msg
    with pytest.raises(ArloValueError, match="'policy_class'") as err:
        ModelGenerationMushroomOnlineDQN(eval_metric=metric, obj_name="dqn", algo_params={
            "policy_class": Categorical(hp_name="policy_class", current_actual_value=None, obj_name="p")})
    assert "'dqn'" in str(err.value)
    dqn = ModelGenerationMushroomOnlineDQN(eval_metric=metric, obj_name="dqn")
    params = dqn.get_params()
    params["n_epochz"] = Integer(hp_name="n_epochz", current_actual_value=1, obj_name="e")
    with pytest.raises(ArloValueError, match="did you mean 'n_epochs'"):
        dqn.set_params(params)


def test_an_algo_params_typo_is_refused_before_data_generation(tmp_path):
    from stages import DataGenerationRandomUniformPolicy

    metric = car_on_hill_metric(1)
    with pytest.raises(ArloValueError, match="n_sample"):
        DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name="gen", algo_params={
            "n_sample": Integer(hp_name="n_sample", current_actual_value=10, obj_name="n")})


def test_pass_through_and_declared_extra_keys_still_work(car_data):
    from sklearn.ensemble import ExtraTreesRegressor

    from stages import FeatureEngineeringNystroemMap, ModelGenerationMushroomOfflineFQI

    metric = car_on_hill_metric(1)
    # FQI's extra keys are its regressor's keyword arguments, checked against the regressor (before work)
    fqi = tunable_fqi(metric)
    assert "min_samples_split" in fqi.get_params()
    bad = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi", algo_params={
        "approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor, obj_name="a"),
        "policy_class": Categorical(hp_name="policy_class", current_actual_value=None, obj_name="p")})
    with pytest.raises(ArloValueError, match="'policy_class'"):
        bad.pre_learn_check(train_data=car_data)
    # XGBoost (the default regressor) takes its own arguments beyond the defaults
    ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi", algo_params={
        "max_depth": Integer(hp_name="max_depth", current_actual_value=3, obj_name="md")})
    # a block lists optional names in extra_params
    nys = FeatureEngineeringNystroemMap(eval_metric=metric, obj_name="nys", algo_params={
        "degree": Integer(hp_name="degree", current_actual_value=2, obj_name="d")})
    assert "degree" in nys.get_params()
    with pytest.raises(ArloValueError, match="did you mean 'degree'"):
        FeatureEngineeringNystroemMap(eval_metric=metric, obj_name="nys", algo_params={
            "degre": Integer(hp_name="degre", current_actual_value=2, obj_name="d")})

    # a block that declares no defaults reads what it is given; one may declare accepts_extra_params
    class Free(ModelGeneration):
        capabilities = Capabilities(online=True, offline=True)
        stage_function = staticmethod(_score_stage)

    class Open(_ScoreBlock):
        accepts_extra_params = True

    anything = {"whatever": Integer(hp_name="whatever", current_actual_value=1, obj_name="w")}
    assert "whatever" in Free(eval_metric=metric, obj_name="free", algo_params=anything).get_params()
    assert "whatever" in Open(eval_metric=metric, obj_name="open", algo_params=anything).get_params()
    with pytest.raises(ArloValueError, match="'whatever'"):
        _ScoreBlock(eval_metric=metric, obj_name="closed", algo_params=anything)
