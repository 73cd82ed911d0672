"""The ARLO reference's DataGeneration, DataPreparation, FeatureEngineering and ModelGeneration examples."""

import numpy as np
import pytest
from xgboost import XGBRegressor

from arlo_dag import BlockOutput, Categorical, Integer, Real, TabularDataSet
from stages import (
    DataGenerationMEPOL,
    DataGenerationRandomUniformPolicy,
    DataPreparation1NNImputation,
    DataPreparationIdentity,
    DataPreparationMeanImputation,
    FeatureEngineeringFSCMI,
    FeatureEngineeringIdentity,
    FeatureEngineeringNystroemMap,
    FeatureEngineeringRFS,
    ModelGenerationMushroomOfflineFQI,
)
from tests.compat.arlo_style import car_on_hill, car_on_hill_data, data_gen, discounted_reward, finite, small_lqg


# -- DataGeneration ----------------------------------------------------------------------------------------------------
def test_random_uniform_policy_defaults_and_learn():
    metric = discounted_reward()
    # __init__(eval_metric, obj_name, seeder=2, algo_params=None, log_mode='console', checkpoint_log_path=None, ...)
    default = DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name='dg', seeder=2, algo_params=None,
                                                log_mode='console', checkpoint_log_path=None, verbosity=3, n_jobs=1,
                                                job_type='process')
    assert default.get_params()['n_samples'].current_actual_value == 10000  # 'n_samples': 10000
    assert default.works_on_offline_rl and not default.works_on_online_rl and default.is_parametrised
    assert default.pipeline_type == 'offline'
    block = DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name='dg_threads', n_jobs=2, job_type='thread',
                                              verbosity=0, algo_params={'n_samples': Integer(
                                                  hp_name='n_samples', current_actual_value=250, obj_name='ns')})
    res = block.learn(env=car_on_hill())
    assert isinstance(res, BlockOutput) and isinstance(res.train_data, TabularDataSet)
    assert len(res.train_data.dataset) == 250
    assert np.isin(res.train_data.get_actions(), [0, 1]).all()  # Discrete(2): actions as numpy arrays
    new = {'n_samples': Integer(hp_name='n_samples', current_actual_value=20, obj_name='ns')}
    assert block.set_params(new_params=new) is True and block.get_params()['n_samples'].current_actual_value == 20


def test_mepol_defaults_and_tiny_learn():
    metric = discounted_reward()
    default = DataGenerationMEPOL(eval_metric=metric, obj_name='mepol_default', seeder=2, algo_params=None)
    values = {k: hp.current_actual_value for k, hp in default.get_params().items()}
    expected = {'n_samples': 10000, 'train_steps': 100, 'batch_size': 5000, 'create_policy_learning_rate': 0.00025,
                'state_filter': None, 'zero_mean_start': 1, 'hidden_sizes': [300, 300], 'log_std_init': -0.5,
                'eps': 1e-15, 'k': 30, 'kl_threshold': 0.1, 'max_off_iters': 20, 'use_backtracking': 1,
                'backtrack_coeff': 2, 'max_backtrack_try': 10, 'learning_rate': 1e-3, 'num_traj': 20,
                'traj_len': 500, 'num_epochs': 100, 'full_entropy_traj_scale': 2}
    assert {k: values[k] for k in expected} == expected
    assert not default.works_on_discrete_action_space and not default.works_on_discrete_observation_space
    params = default.get_params()
    for name, value in {'n_samples': 100, 'train_steps': 2, 'batch_size': 50, 'hidden_sizes': [8], 'k': 4,
                        'num_traj': 4, 'traj_len': 10, 'num_epochs': 1, 'max_off_iters': 2}.items():
        params[name] = params[name].with_value(value) if hasattr(params[name], 'with_value') else params[name]
    block = DataGenerationMEPOL(eval_metric=metric, obj_name='mepol', algo_params=params, verbosity=0)
    res = block.learn(env=small_lqg())
    assert len(res.train_data.dataset) == 100 and finite(res.train_data.get_states())


# -- DataPreparation ---------------------------------------------------------------------------------------------------
def _with_missing_states(data):
    states = data.get_states().astype(float).copy()
    states[::7, 0] = np.nan
    return data.copy_with(states=states)


def test_data_preparation_identity():
    data = car_on_hill_data(100)
    block = DataPreparationIdentity(eval_metric=discounted_reward(), obj_name='dp', seeder=2, log_mode='console',
                                    checkpoint_log_path=None, verbosity=0, n_jobs=1, job_type='process')
    res = block.learn(train_data=data)
    assert res.train_data == data
    assert block.get_params() in (None, {})  # the block has no parameters
    assert not block.is_parametrised


def test_1nn_imputation():
    data = _with_missing_states(car_on_hill_data(100))
    block = DataPreparation1NNImputation(eval_metric=discounted_reward(), obj_name='knn', seeder=2, verbosity=0)
    res = block.learn(train_data=data)
    assert not np.isnan(res.train_data.get_states()).any()
    assert len(res.train_data.dataset) == 100


def test_mean_imputation_on_box_spaces():
    metric = discounted_reward()
    lqg_data = data_gen(metric, n_samples=60).learn(env=small_lqg()).train_data
    data = _with_missing_states(lqg_data)
    block = DataPreparationMeanImputation(eval_metric=metric, obj_name='mean', seeder=2, verbosity=0)
    assert block.works_on_box_action_space and not block.works_on_discrete_action_space
    states = block.learn(train_data=data).train_data.get_states()
    assert not np.isnan(states).any()
    assert states[0, 0] == pytest.approx(np.nanmean(data.get_states()[:, 0]))


# -- FeatureEngineering ------------------------------------------------------------------------------------------------
def _defaults(cls, metric, obj_name, seeder=2, **kw):
    """(block, its params): a feature engineering block built with its defaults as ARLO's examples build it, no
    algo_params and no data generation block for the env wrap; ``kw`` are its other keyword arguments."""
    block = cls(eval_metric=metric, obj_name=obj_name, seeder=seeder, algo_params=None,
                data_gen_block_for_env_wrap=None, **kw)
    return block, block.get_params()


def test_feature_engineering_identity_on_env_and_data():
    data, env = car_on_hill_data(50), car_on_hill()
    block = FeatureEngineeringIdentity(eval_metric=discounted_reward(), obj_name='fe', verbosity=0)
    res = block.learn(train_data=data, env=env)
    assert res.train_data == data
    assert res.env is not None and res.env.observation_space.shape == (2,)


def test_rfs_defaults_and_learn_on_data():
    metric = discounted_reward()
    default, params = _defaults(FeatureEngineeringRFS, metric, 'rfs_default')
    assert params['threshold'].current_actual_value == 0.1 and params['n_recursions'].current_actual_value == 100
    assert isinstance(params['feature_selector'].current_actual_value, XGBRegressor)
    assert default.data_gen_block_for_env_wrap.get_params()['n_samples'].current_actual_value == 100000
    rfs = FeatureEngineeringRFS(eval_metric=metric, obj_name='rfs', verbosity=0, algo_params={
        'threshold': Real(hp_name='threshold', current_actual_value=0.1, obj_name='thr'),
        'n_recursions': Integer(hp_name='n_recursions', current_actual_value=10, obj_name='nr'),
        'feature_selector': Categorical(hp_name='feature_selector', obj_name='fs',
                                        current_actual_value=XGBRegressor(n_estimators=10, random_state=0))})
    res = rfs.learn(train_data=car_on_hill_data(300))
    new_dim = res.train_data.observation_space.shape[0]
    assert 1 <= new_dim <= 2 and res.train_data.get_states().shape[1] == new_dim


def test_fscmi_defaults_and_ordered_features():
    metric = discounted_reward()
    _, params = _defaults(FeatureEngineeringFSCMI, metric, 'fscmi_default')
    assert params['threshold'].current_actual_value == 0.1 and params['k'].current_actual_value == 5
    fscmi = FeatureEngineeringFSCMI(eval_metric=metric, obj_name='fscmi', verbosity=0, algo_params={
        'threshold': Real(hp_name='threshold', current_actual_value=-10.0, obj_name='thr'),
        'k': Integer(hp_name='k', current_actual_value=5, obj_name='k')},
        data_gen_block_for_env_wrap=data_gen(metric, n_samples=300, obj_name='dg_wrap'))
    res = fscmi.learn(env=car_on_hill())  # env only: fitted on a dataset drawn by data_gen_block_for_env_wrap
    assert res.env is not None
    # ARLO's member holding the selection order
    assert sorted(fscmi.ordered_features) == [0, 1]


def test_nystroem_defaults_and_env_wrap():
    metric = discounted_reward()
    _, params = _defaults(FeatureEngineeringNystroemMap, metric, 'nys_default', seeder=4, n_jobs=1)
    values = {k: hp.current_actual_value for k, hp in params.items()}
    assert values == {'kernel': 'rbf', 'gamma': 0.1, 'n_components': 100, 'random_state': 4, 'n_jobs': 1}
    nys = FeatureEngineeringNystroemMap(eval_metric=metric, obj_name='nys', verbosity=0, algo_params={
        'kernel': Categorical(hp_name='kernel', current_actual_value='rbf', obj_name='kern'),
        'gamma': Real(hp_name='gamma', current_actual_value=0.1, obj_name='g'),
        'n_components': Integer(hp_name='n_components', current_actual_value=6, obj_name='nc'),
        'random_state': Integer(hp_name='random_state', current_actual_value=2, obj_name='rs'),
        'n_jobs': Integer(hp_name='n_jobs', current_actual_value=1, obj_name='nj')},
        data_gen_block_for_env_wrap=data_gen(metric, n_samples=100, obj_name='dg_wrap'))
    res = nys.learn(env=car_on_hill())
    assert res.env.observation_space.shape == (6,)
    res = nys.learn(train_data=car_on_hill_data(80))
    assert res.train_data.get_states().shape == (80, 6) and res.train_data.get_next_states().shape == (80, 6)


# -- ModelGeneration ---------------------------------------------------------------------------------------------------
def test_model_generation_get_params_is_flat_deep_copy_and_walk_dict():
    metric = discounted_reward()
    block = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name='fqi', seeder=2, verbosity=0)
    structured = {'a': {'b': Integer(hp_name='b', current_actual_value=1, obj_name='b')},
                  'c': Integer(hp_name='c', current_actual_value=2, obj_name='c')}
    flat = block._walk_dict_to_flatten_it(structured_dict=structured, dict_to_fill={})
    assert set(flat) == {'b', 'c'}
    params = block.get_params()
    assert all(not isinstance(v, dict) for v in params.values())
    assert params is not block.get_params()


def test_construct_policy():
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter

    from arlo_dag import BasePolicy

    block = ModelGenerationMushroomOfflineFQI(eval_metric=discounted_reward(), obj_name='fqi', verbosity=0)
    policy = block.construct_policy(policy=EpsGreedy(epsilon=Parameter(value=0.)), regressor_type='action_regressor',
                                    approximator=None)
    assert isinstance(policy, BasePolicy) and policy.regressor_type == 'action_regressor'
