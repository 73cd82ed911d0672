"""The subclasses that take ``seeder`` and ``**unit_args`` still accept the reference's unit
arguments by keyword (as ARLO scripts pass them), keep them, and refuse a misspelt one."""

import numpy as np
import pytest
from sklearn.kernel_approximation import Nystroem

from arlo_dag import (
    AutoFeatureEngineering,
    AutoModelGeneration,
    AutoRLPipeline,
    Box,
    DiscountedReward,
    Discrete,
    LoadSameEnv,
    OfflineRLPipeline,
    TabularDataSet,
    TimeSeriesRollingAverageDiscountedReward,
    TunerOptuna,
)
from arlo_dag.core.unit import UNIT_DEFAULTS
from arlo_dag.engine.dag import stage_identity
from pipelines.tune_problems import car_on_hill_env, tunable_fqi, tunable_offline_pipeline
from stages import (
    DataPreparationIdentity,
    FeatureEngineeringIdentity,
    FeatureEngineeringRFS,
    GridStartsDiscountedReward,
    ModelGenerationMushroomOnlineGPOMDP,
    NystroemObservationWrapper,
    SelectedStateFeaturesWrapper,
)
from stages.data.preparation import identity_data_stage

TAIL = {"seeder": 5, "log_mode": "console", "checkpoint_log_path": "ckpt", "verbosity": 0, "n_jobs": 2,
        "job_type": "thread"}


def _metric(**kw):
    return DiscountedReward(obj_name="m", n_episodes=1, verbosity=0, **kw)


def _tuner(block, name, tmp_path):
    return TunerOptuna(block_to_opt=block, eval_metric=_metric(), input_loader=LoadSameEnv("e"), obj_name=name,
                       n_trials=1, n_holdout_seeds=0, run_dir=str(tmp_path / name), verbosity=0, progress=False,
                       create_heatmap=False)


def _fitted_nystroem():
    return Nystroem(n_components=3, random_state=0).fit(np.random.default_rng(0).normal(size=(20, 2)))


BUILDERS = {
    "TabularDataSet": lambda tmp, **kw: TabularDataSet(
        dataset=None, observation_space=Box(low=-np.ones(2), high=np.ones(2)), action_space=Discrete(2),
        discrete_actions=True, discrete_observations=False, gamma=0.9, horizon=10, obj_name="d", **kw),
    "DiscountedReward": lambda tmp, **kw: DiscountedReward(obj_name="m", n_episodes=1, **kw),
    "TimeSeriesRollingAverageDiscountedReward": lambda tmp, **kw: TimeSeriesRollingAverageDiscountedReward(
        obj_name="ts", n_episodes_train=1, n_evaluations=1, n_episodes_eval=1, **kw),
    "GridStartsDiscountedReward": lambda tmp, **kw: GridStartsDiscountedReward(obj_name="g", n_points=3, **kw),
    "OfflineRLPipeline": lambda tmp, **kw: OfflineRLPipeline(list_of_block_objects=[], eval_metric=_metric(),
                                                             obj_name="p", **kw),
    "AutoModelGeneration": lambda tmp, **kw: AutoModelGeneration(eval_metric=_metric(), obj_name="amg", **kw),
    "AutoFeatureEngineering": lambda tmp, **kw: AutoFeatureEngineering(
        eval_metric=_metric(), obj_name="afe", tuner_blocks_dict={"fe": _tuner(OfflineRLPipeline(
            [FeatureEngineeringRFS(eval_metric=_metric(), obj_name="rfs", verbosity=0),
             tunable_fqi(_metric(), name="fqi")], eval_metric=_metric(), obj_name="fe_fqi"), "fe", tmp)}, **kw),
    "AutoRLPipeline": lambda tmp, **kw: AutoRLPipeline(
        eval_metric=_metric(), obj_name="arl", tuner_blocks_dict={"p": _tuner(
            tunable_offline_pipeline(_metric(), n_samples=50, name="p"), "p", tmp)}, **kw),
    "ModelGenerationMushroomOnlineGPOMDP": lambda tmp, **kw: ModelGenerationMushroomOnlineGPOMDP(
        eval_metric=_metric(), obj_name="gpomdp", deterministic_output_policy=False, **kw),
    "FeatureEngineeringIdentity": lambda tmp, **kw: FeatureEngineeringIdentity(eval_metric=_metric(), obj_name="fe",
                                                                               **kw),
    "FeatureEngineeringRFS": lambda tmp, **kw: FeatureEngineeringRFS(eval_metric=_metric(), obj_name="rfs", **kw),
    "SelectedStateFeaturesWrapper": lambda tmp, **kw: SelectedStateFeaturesWrapper(
        env=car_on_hill_env(), selected_state_features=[1], **kw),
    "NystroemObservationWrapper": lambda tmp, **kw: NystroemObservationWrapper(
        env=car_on_hill_env(), nystroem=_fitted_nystroem(), **kw),
}


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_the_unit_arguments_pass_on_by_keyword(name, tmp_path):
    tail = {**TAIL, "checkpoint_log_path": str(tmp_path / "ckpt")}
    unit = BUILDERS[name](tmp_path, **tail)
    assert unit.unit_args() == tail
    assert BUILDERS[name](tmp_path, verbosity=0).unit_args() == {**UNIT_DEFAULTS, "verbosity": 0}
    with pytest.raises(TypeError, match="verbosty"):
        BUILDERS[name](tmp_path, verbosty=0)


def test_a_bad_unit_argument_is_named_through_the_subclass(tmp_path):
    with pytest.raises(ValueError, match="job_type"):
        BUILDERS["DiscountedReward"](tmp_path, job_type="gpu")
    with pytest.raises(ValueError, match="n_jobs"):
        BUILDERS["FeatureEngineeringRFS"](tmp_path, n_jobs=0)


def test_the_default_env_wrap_data_generation_shares_only_seed_parallel_and_verbosity_settings(tmp_path):
    tail = {**TAIL, "log_mode": "file", "checkpoint_log_path": str(tmp_path / "ckpt")}
    gen = BUILDERS["FeatureEngineeringRFS"](tmp_path, **tail).data_gen_block_for_env_wrap
    assert gen.unit_args() == {**UNIT_DEFAULTS, "seeder": 5, "verbosity": 0, "n_jobs": 2, "job_type": "thread"}
    assert gen.obj_name == "rfs_data_gen_for_env_wrap"


def test_feature_engineering_identity_runs_the_one_identity_stage_under_its_own_name():
    fe = FeatureEngineeringIdentity(eval_metric=_metric(), obj_name="x", verbosity=0)
    dp = DataPreparationIdentity(eval_metric=_metric(), obj_name="x", verbosity=0)
    assert fe.stage_function is identity_data_stage is dp.stage_function
    (fe_node,), (dp_node,) = fe.plan_nodes(None), dp.plan_nodes(None)
    assert stage_identity(fe_node.owner, fe_node.fn) != stage_identity(dp_node.owner, dp_node.fn)
