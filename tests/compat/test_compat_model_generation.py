"""The ARLO reference's online model generation, offline model generation, the default tuner dictionary
and AutoModelGeneration."""

import os

import pytest
import torch
import torch.nn.functional as F
from mushroom_rl.approximators.parametric import TorchApproximator
from mushroom_rl.core import MDPInfo
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import LinearParameter
from mushroom_rl.utils.replay_memory import ReplayMemory
from xgboost import XGBRegressor

from arlo_dag import (
    AutoModelGeneration,
    Categorical,
    DiscountedReward,
    Integer,
    LoadSameEnv,
    LoadUniformSubSampleWithReplacement,
    LoadUniformSubSampleWithReplacementAndEnv,
    OfflineRLPipeline,
    Real,
    TDError,
    TunerGenetic,
    TunerOptuna,
)
from arlo_dag.tuners import automatic_model_generation_default
from stages import (
    BaseCartPole,
    DQNNetwork,
    ModelGenerationMushroomOfflineDoubleFQI,
    ModelGenerationMushroomOfflineFQI,
    ModelGenerationMushroomOfflineLSPI,
    ModelGenerationMushroomOnlineDDPG,
    ModelGenerationMushroomOnlineDQN,
    ModelGenerationMushroomOnlineGPOMDP,
    ModelGenerationMushroomOnlinePPO,
    ModelGenerationMushroomOnlineSAC,
)
from tests.compat.arlo_style import (
    car_on_hill,
    car_on_hill_data,
    data_gen,
    discounted_reward,
    finite,
    fqi,
    fqi_algo_params,
    small_lqg,
)


def _cartpole():
    return BaseCartPole(obj_name='cartpole', horizon=30, verbosity=0)


def _values(block):
    return {k: hp.current_actual_value for k, hp in block.algo_params.items()}


def _budget(n_steps=60, n_steps_per_fit=20, n_epochs=1, **extra):
    """The online blocks' loop keys as ARLO scripts write them (None where the reference's defaults hold None)."""
    out = {
        'n_epochs': Integer(hp_name='n_epochs', current_actual_value=n_epochs, obj_name='n_epochs'),
        'n_steps': Integer(hp_name='n_steps', current_actual_value=n_steps, obj_name='n_steps'),
        'n_steps_per_fit': Integer(hp_name='n_steps_per_fit', current_actual_value=n_steps_per_fit,
                                   obj_name='n_steps_per_fit'),
        'n_episodes': Integer(hp_name='n_episodes', current_actual_value=None, obj_name='n_episodes'),
        'n_episodes_per_fit': Integer(hp_name='n_episodes_per_fit', current_actual_value=None,
                                      obj_name='n_episodes_per_fit'),
    }
    for k, v in extra.items():
        cls = Real if isinstance(v, float) else Integer
        out[k] = cls(hp_name=k, current_actual_value=v, obj_name=k)
    return out


def _check_online_output(block, out, tmp_path):
    assert out.policy is not None and finite(out.policy_eval['eval_mean'])
    assert block.dict_of_evals and all(finite(v) for v in block.dict_of_evals.values())
    path = block.plot_dict_of_evals(path=str(tmp_path / f'{block.obj_name}.html'))
    assert os.path.getsize(path) > 0


def _default_values(block_cls, name, env, **unit_args):
    """The values of a ``block_cls`` built with ``algo_params=None`` and fully instantiated for ``env``."""
    block = block_cls(eval_metric=discounted_reward(), obj_name=name, algo_params=None, verbosity=0, **unit_args)
    assert block.full_block_instantiation(info_MDP=env.info) is True
    return _values(block)


def _check_learns(block_cls, name, algo_params, env, tmp_path):
    """A ``block_cls`` with ``algo_params`` learns on ``env``: a policy, finite evaluations, a plot."""
    block = block_cls(eval_metric=discounted_reward(), obj_name=name, algo_params=algo_params, verbosity=0)
    _check_online_output(block, block.learn(env=env), tmp_path)


def _learns_in_pipeline(metric, block, name):
    """An offline pipeline of 200 random CarOnHill samples and ``block`` learns a policy with a finite evaluation."""
    pipe = OfflineRLPipeline(list_of_block_objects=[data_gen(metric, 200), block], eval_metric=metric,
                             obj_name=name, verbosity=0)
    out = pipe.learn(env=car_on_hill())
    assert out.policy is not None and finite(out.policy_eval['eval_mean'])


# -- DQN ------------------------------------------------------------------------------------------------------
def test_dqn_defaults_via_full_block_instantiation():
    env = _cartpole()
    block = ModelGenerationMushroomOnlineDQN(eval_metric=discounted_reward(), obj_name='dqn',
                                             regressor_type='q_regressor', seeder=2, algo_params=None,
                                             log_mode='console', checkpoint_log_path=None, verbosity=3, n_jobs=1,
                                             job_type='process', deterministic_output_policy=True)
    assert block.works_on_discrete_action_space and not block.works_on_box_action_space
    assert block.fully_instantiated is False
    assert block.full_block_instantiation(info_MDP=env.info) is True
    assert block.fully_instantiated is True and isinstance(block.info_MDP, MDPInfo)
    v = _values(block)
    assert isinstance(v['epsilon'], LinearParameter)
    assert v['optimizer'] is torch.optim.Adam and v['lr'] == 0.0001 and v['critic_loss'] is F.smooth_l1_loss
    assert (v['batch_size'], v['target_update_frequency'], v['initial_replay_size'], v['max_replay_size']) == (
        32, 250, 50000, 1000000)
    assert v['clip_reward'] is False
    assert (v['n_epochs'], v['n_steps'], v['n_steps_per_fit'], v['n_episodes'], v['n_episodes_per_fit']) == (
        10, None, None, 500, 50)


@pytest.mark.slow
def test_dqn_learns_with_arlo_algo_params(tmp_path):
    # the reference's full flat DQN dict, as ARLO scripts pass it, with a tiny budget
    algo_params = {
        'epsilon': Categorical(hp_name='epsilon', obj_name='epsilon',
                               current_actual_value=LinearParameter(value=1, threshold_value=0.01, n=100)),
        'policy': Categorical(hp_name='policy', obj_name='policy', current_actual_value=EpsGreedy),
        'approximator': Categorical(hp_name='approximator', obj_name='approximator',
                                    current_actual_value=TorchApproximator),
        'network': Categorical(hp_name='network', obj_name='network', current_actual_value=DQNNetwork),
        'optimizer': Categorical(hp_name='optimizer', obj_name='optimizer', current_actual_value=torch.optim.Adam),
        'lr': Real(hp_name='lr', obj_name='lr', current_actual_value=1e-3, range_of_values=[1e-5, 1e-1]),
        'critic_loss': Categorical(hp_name='critic_loss', obj_name='critic_loss', current_actual_value=F.smooth_l1_loss),
        'batch_size': Integer(hp_name='batch_size', obj_name='batch_size', current_actual_value=16),
        'target_update_frequency': Integer(hp_name='target_update_frequency', obj_name='tuf', current_actual_value=20),
        'replay_memory': Categorical(hp_name='replay_memory', obj_name='replay_memory', current_actual_value=ReplayMemory),
        'initial_replay_size': Integer(hp_name='initial_replay_size', obj_name='irs', current_actual_value=50),
        'max_replay_size': Integer(hp_name='max_replay_size', obj_name='mrs', current_actual_value=1000),
        'clip_reward': Categorical(hp_name='clip_reward', obj_name='clip_reward', current_actual_value=False),
        **_budget(n_steps=100, n_steps_per_fit=1),
    }
    block = ModelGenerationMushroomOnlineDQN(eval_metric=discounted_reward(), obj_name='dqn', algo_params=algo_params,
                                             verbosity=0)
    out = block.learn(env=_cartpole())
    _check_online_output(block, out, tmp_path)


# -- PPO, SAC, DDPG, GPOMDP ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_ppo_defaults_and_learn_discrete(tmp_path):
    v = _default_values(ModelGenerationMushroomOnlinePPO, 'ppo', _cartpole(), regressor_type='generic_regressor',
                        seeder=2, deterministic_output_policy=True)
    assert (v['actor_lr'], v['critic_lr'], v['n_epochs_policy'], v['batch_size'], v['eps_ppo'], v['lam'],
            v['ent_coeff']) == (0.0003, 0.0003, 10, 64, 0.2, 0.95, 0)
    assert v['actor_class'] is torch.optim.Adam and v['loss'] is F.mse_loss
    _check_learns(ModelGenerationMushroomOnlinePPO, 'ppo', _budget(n_steps=60, n_steps_per_fit=30), _cartpole(), tmp_path)


@pytest.mark.slow
def test_sac_defaults_hold_none_and_learn(tmp_path):
    v = _default_values(ModelGenerationMushroomOnlineSAC, 'sac', small_lqg())
    assert (v['batch_size'], v['initial_replay_size'], v['max_replay_size'], v['warmup_transitions'], v['tau'],
            v['lr_alpha'], v['log_std_min'], v['log_std_max'], v['target_entropy']) == (
        256, 50000, 1000000, 100, 0.005, 0.0003, -20, 2, None)
    # 'target_entropy': None as a Real hyper-parameter, as ARLO scripts write it (a hyper-parameter's value can be anything)
    params = _budget(n_steps=40, n_steps_per_fit=1, initial_replay_size=20, batch_size=8, warmup_transitions=10)
    params['target_entropy'] = Real(hp_name='target_entropy', current_actual_value=None, obj_name='target_entropy')
    _check_learns(ModelGenerationMushroomOnlineSAC, 'sac', params, small_lqg(), tmp_path)


@pytest.mark.slow
def test_ddpg_defaults_and_learn(tmp_path):
    v = _default_values(ModelGenerationMushroomOnlineDDPG, 'ddpg', small_lqg())
    assert (v['actor_lr'], v['critic_lr'], v['batch_size'], v['tau'], v['policy_delay']) == (0.001, 0.001, 100, 0.005, 1)
    _check_learns(ModelGenerationMushroomOnlineDDPG, 'ddpg',
                  _budget(n_steps=40, n_steps_per_fit=1, initial_replay_size=20, batch_size=8), small_lqg(), tmp_path)


def test_gpomdp_defaults_and_learn(tmp_path):
    from mushroom_rl.approximators.parametric import LinearApproximator
    from mushroom_rl.policy import StateStdGaussianPolicy

    v = _default_values(ModelGenerationMushroomOnlineGPOMDP, 'gpomdp', small_lqg())
    assert v['policy'] is StateStdGaussianPolicy and v['approximator'] is LinearApproximator and v['eps'] == 1e-2
    params = {
        'n_epochs': Integer(hp_name='n_epochs', current_actual_value=1, obj_name='n_epochs'),
        'n_steps': Integer(hp_name='n_steps', current_actual_value=None, obj_name='n_steps'),
        'n_steps_per_fit': Integer(hp_name='n_steps_per_fit', current_actual_value=None, obj_name='n_steps_per_fit'),
        'n_episodes': Integer(hp_name='n_episodes', current_actual_value=4, obj_name='n_episodes'),
        'n_episodes_per_fit': Integer(hp_name='n_episodes_per_fit', current_actual_value=2, obj_name='nepf')}
    _check_learns(ModelGenerationMushroomOnlineGPOMDP, 'gpomdp', params, small_lqg(), tmp_path)


# -- offline blocks -----------------------------------------------------------------------------------------------
def test_fqi_defaults_and_n_train_samples():
    data = car_on_hill_data(50)
    block = ModelGenerationMushroomOfflineFQI(eval_metric=discounted_reward(), obj_name='fqi',
                                              regressor_type='action_regressor', n_train_samples=None, seeder=2,
                                              algo_params=None, log_mode='console', checkpoint_log_path=None,
                                              verbosity=3, n_jobs=1, job_type='process')
    assert block.n_train_samples.current_actual_value == 10000
    assert block.n_train_samples.range_of_values == [100, 1000000]
    assert block.full_block_instantiation(info_MDP=data.info) is True
    v = _values(block)
    assert isinstance(v['policy'], EpsGreedy) and v['approximator'] is XGBRegressor
    assert {k: v[k] for k in ('n_iterations', 'n_estimators', 'subsample', 'colsample_bytree', 'colsample_bylevel',
                               'learning_rate', 'verbosity', 'random_state', 'n_jobs')} == {
        'n_iterations': 10, 'n_estimators': 300, 'subsample': 0.8, 'colsample_bytree': 0.3,
        'colsample_bylevel': 0.7, 'learning_rate': 0.08, 'verbosity': 0, 'random_state': 3, 'n_jobs': 1}


def test_fqi_learn_on_train_data_alone():
    # learn() fits the algorithm on the train_data and returns the policy (no env given)
    block = fqi(discounted_reward())
    out = block.learn(train_data=car_on_hill_data(200))
    assert out.policy is not None


@pytest.mark.slow
def test_fqi_builds_its_policy_from_partial_algo_params():
    # the block builds its epsilon-greedy policy; only the approximator settings are given here
    params = {k: hp for k, hp in fqi_algo_params().items() if k != 'policy'}
    metric = discounted_reward()
    block = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name='fqi_no_policy', algo_params=params,
                                              verbosity=0)
    _learns_in_pipeline(metric, block, 'p')


@pytest.mark.slow
def test_double_fqi_in_pipeline():
    metric = discounted_reward()
    params = fqi_algo_params()
    block = ModelGenerationMushroomOfflineDoubleFQI(eval_metric=metric, obj_name='double_fqi', algo_params=params,
                                                    regressor_type='action_regressor', verbosity=0)
    _learns_in_pipeline(metric, block, 'dfqi_pipe')


@pytest.mark.slow
def test_lspi_defaults_in_pipeline():
    metric = discounted_reward()
    block = ModelGenerationMushroomOfflineLSPI(eval_metric=metric, obj_name='lspi', regressor_type='action_regressor',
                                               n_train_samples=None, seeder=2, algo_params=None, verbosity=0)
    _learns_in_pipeline(metric, block, 'lspi_pipe')
    v = _values(block) if block.algo_params else {}
    if v:
        assert isinstance(v['policy'], EpsGreedy) and v['epsilon'] == 1e-2


# -- the default tuner dictionary --------------------------------------------------------------------------------------
def test_automatic_model_generation_default():
    data, env = car_on_hill_data(50), car_on_hill()
    with_env = automatic_model_generation_default(train_data=data, env=env, online=False)
    tuner = next(t for t in with_env.values() if isinstance(t.block_to_opt, ModelGenerationMushroomOfflineFQI))
    assert isinstance(tuner, TunerGenetic) and isinstance(tuner.eval_metric, DiscountedReward)
    assert tuner.eval_metric.n_episodes == 10
    assert isinstance(tuner.input_loader, LoadUniformSubSampleWithReplacementAndEnv)
    assert tuner.input_loader.single_split_length == 10000
    no_env = automatic_model_generation_default(train_data=data, env=None, online=False)
    tuner = next(t for t in no_env.values() if isinstance(t.block_to_opt, ModelGenerationMushroomOfflineFQI))
    assert isinstance(tuner.eval_metric, TDError) and isinstance(tuner.input_loader, LoadUniformSubSampleWithReplacement)
    online = automatic_model_generation_default(env=_cartpole(), online=True)
    tuner = next(t for t in online.values() if isinstance(t.block_to_opt, ModelGenerationMushroomOnlinePPO))
    assert isinstance(tuner, TunerGenetic) and isinstance(tuner.input_loader, LoadSameEnv)


# -- AutoModelGeneration -----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_auto_model_generation_in_offline_pipeline():
    metric = discounted_reward()
    tuner_blocks_dict = {
        'fqi_genetic': TunerGenetic(block_to_opt=fqi(metric, obj_name='fqi_a'), eval_metric=metric,
                                    input_loader=LoadUniformSubSampleWithReplacementAndEnv(obj_name='l',
                                                                                          single_split_length=150),
                                    obj_name='fqi_genetic', n_agents=2, n_generations=1, n_holdout_seeds=0,
                                    create_heatmap=False, progress=False, verbosity=0),
        'dfqi_optuna': TunerOptuna(block_to_opt=ModelGenerationMushroomOfflineDoubleFQI(
            eval_metric=metric, obj_name='dfqi', algo_params=fqi_algo_params(), verbosity=0), eval_metric=metric,
            input_loader=LoadUniformSubSampleWithReplacementAndEnv(obj_name='l', single_split_length=150),
            obj_name='dfqi_optuna', n_trials=2, n_holdout_seeds=0, create_heatmap=False, progress=False, verbosity=0)}
    auto = AutoModelGeneration(eval_metric=metric, obj_name='auto_mg', seeder=2, tuner_blocks_dict=tuner_blocks_dict,
                               log_mode='console', checkpoint_log_path=None, verbosity=0, n_jobs=1,
                               job_type='process')
    assert auto.is_parametrised is False and auto.works_on_online_rl and auto.works_on_offline_rl
    assert auto.full_block_instantiation(info_MDP=car_on_hill().info) is True
    assert auto.pre_learn_check(env=car_on_hill()) is True
    _learns_in_pipeline(metric, auto, 'auto_pipe')
    assert set(auto.get_params()) == {'fqi_genetic', 'dfqi_optuna'}
