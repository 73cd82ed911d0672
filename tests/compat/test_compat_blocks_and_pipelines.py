"""The ARLO reference's Block, RLPipeline, OnlineRLPipeline, OfflineRLPipeline and AutoRLPipeline examples."""

import pytest
from mushroom_rl.core import MDPInfo

from arlo_dag import (
    AutoRLPipeline,
    BlockOutput,
    CapabilityError,
    Integer,
    LoadSameEnv,
    OfflineRLPipeline,
    OnlineRLPipeline,
    PipelineConsistencyError,
    SomeSpecificMetric,
    TunerGenetic,
    TunerOptuna,
)
from stages import BaseCartPole, DataPreparationIdentity, FeatureEngineeringIdentity, ModelGenerationMushroomOnlineDQN
from tests.compat.arlo_style import car_on_hill, car_on_hill_data, data_gen, discounted_reward, finite, fqi, tiny_dqn


# -- Block -----------------------------------------------------------------------------------------------------
def test_block_members_and_metric_methods():
    metric = discounted_reward()
    # every block keeps Block's initialiser: (eval_metric, obj_name, seeder=2, log_mode='console', ...)
    block = FeatureEngineeringIdentity(eval_metric=metric, obj_name='fe', seeder=2, log_mode='console',
                                       checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type='process')
    assert block.works_on_online_rl and block.works_on_offline_rl
    assert block.works_on_box_action_space and block.works_on_discrete_action_space
    assert block.works_on_box_observation_space and block.works_on_discrete_observation_space
    assert block.pipeline_type in ('online', 'offline')
    assert block.is_learn_successful is False and block.block_eval is None
    assert block.is_parametrised is False
    assert block.get_metric() is metric
    other = SomeSpecificMetric(obj_name='other')
    assert block.set_metric(new_metric=other) is True and block.get_metric() is other
    block.update_verbosity(new_verbosity=1)
    assert block.verbosity == 1 and other.verbosity == 1


def test_block_pre_learn_check():
    metric = discounted_reward()
    fe = FeatureEngineeringIdentity(eval_metric=metric, obj_name='fe')
    assert fe.pre_learn_check(train_data=None, env=car_on_hill()) is True
    dqn = ModelGenerationMushroomOnlineDQN(eval_metric=metric, obj_name='dqn')
    from stages import LQG
    # the reference returns False here; we raise (DESIGN: a clear exception instead of False)
    with pytest.raises(CapabilityError):
        dqn.pre_learn_check(train_data=None, env=LQG(obj_name='lqg'))  # Box actions: DQN does not fit


# -- RLPipeline / OfflineRLPipeline ----------------------------------------------------------------------------
def _offline_pipeline(metric):
    return OfflineRLPipeline(list_of_block_objects=[data_gen(metric), DataPreparationIdentity(eval_metric=metric,
                             obj_name='dp'), FeatureEngineeringIdentity(eval_metric=metric, obj_name='fe'),
                             fqi(metric)], eval_metric=metric, obj_name='offline_pipeline', seeder=2,
                             log_mode='console', checkpoint_log_path=None, verbosity=0, n_jobs=1, job_type='process')


@pytest.mark.slow
def test_offline_pipeline_learn_returns_block_output():
    metric = discounted_reward()
    pipeline = _offline_pipeline(metric)
    env = car_on_hill()
    assert pipeline.consistency_check(train_data=None, env=env) is True
    out = pipeline.learn(train_data=None, env=env)
    assert isinstance(out, BlockOutput)
    assert out.train_data is not None and len(out.train_data.dataset) == 300
    assert out.policy is not None and out.env is not None
    assert finite(out.policy_eval['eval_mean']) and finite(out.policy_eval['eval_var'])
    # the metric keeps eval_mean / eval_var (the online and offline pipelines use them to build policy_eval)
    assert metric.eval_mean == out.policy_eval['eval_mean']
    assert len(pipeline.list_of_block_objects_upon_instantiation) == 4


@pytest.mark.slow
def test_offline_pipeline_on_train_data_and_consistency_rules():
    metric = discounted_reward()
    data = car_on_hill_data(300)
    pipe = OfflineRLPipeline(list_of_block_objects=[DataPreparationIdentity(eval_metric=metric, obj_name='dp'),
                                                    fqi(metric)], eval_metric=metric, obj_name='on_data', verbosity=0)
    out = pipe.learn(train_data=data, env=car_on_hill())
    assert out.policy is not None and finite(out.policy_eval['eval_mean'])
    # train_data given and a DataGeneration block present: inconsistent (the reference returns False)
    with pytest.raises(PipelineConsistencyError):
        _offline_pipeline(metric).consistency_check(train_data=data, env=None)
    # wrong order: ModelGeneration before DataGeneration
    bad = OfflineRLPipeline(list_of_block_objects=[fqi(metric), data_gen(metric)], eval_metric=metric, obj_name='b')
    with pytest.raises(PipelineConsistencyError):
        bad.consistency_check(env=car_on_hill())
    with pytest.raises(PipelineConsistencyError):  # empty list
        OfflineRLPipeline(list_of_block_objects=[], eval_metric=metric, obj_name='e').consistency_check(env=car_on_hill())


def test_get_params_set_params_block_owner_flag_and_get_info_mdp():
    metric = discounted_reward()
    pipeline = _offline_pipeline(metric)
    entire_dict = pipeline.get_params()
    assert entire_dict and all(not isinstance(v, dict) for v in entire_dict.values())  # flat
    owners = {hp.hp_name: hp.block_owner_flag for hp in entire_dict.values()}
    assert owners['n_samples'] == 0 and owners['n_estimators'] == 3  # index of the owning block
    key = next(k for k, hp in entire_dict.items() if hp.hp_name == 'n_estimators')
    entire_dict[key] = Integer(hp_name='n_estimators', current_actual_value=6, obj_name='ne')
    entire_dict[key].block_owner_flag = 3
    assert pipeline.set_params(new_params=entire_dict) is True
    assert pipeline.list_of_block_objects[3].get_params()['n_estimators'].current_actual_value == 6
    info = pipeline.get_info_MDP(car_on_hill_data(50))
    assert isinstance(info, MDPInfo) and info.gamma == 0.95 and info.horizon == 50
    pipeline.update_verbosity(new_verbosity=0)
    assert all(b.verbosity == 0 for b in pipeline.list_of_block_objects)


# -- OnlineRLPipeline --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_online_pipeline_learn_and_consistency():
    metric = discounted_reward(n_episodes=2)
    env = BaseCartPole(obj_name='cartpole', horizon=30, verbosity=0)
    pipeline = OnlineRLPipeline(list_of_block_objects=[FeatureEngineeringIdentity(eval_metric=metric, obj_name='fe'),
                                                       tiny_dqn(metric)], eval_metric=metric,
                                obj_name='online_pipeline', seeder=2, log_mode='console', checkpoint_log_path=None,
                                verbosity=0, n_jobs=1, job_type='process')
    out = pipeline.learn(env=env)
    assert out.policy is not None and finite(out.policy_eval['eval_mean'])
    assert pipeline.get_info_MDP(env).action_space.n == 3
    # DataGeneration / DataPreparation blocks make an online pipeline inconsistent
    bad = OnlineRLPipeline(list_of_block_objects=[data_gen(metric), tiny_dqn(metric)], eval_metric=metric,
                           obj_name='bad_online')
    with pytest.raises(PipelineConsistencyError):
        bad.consistency_check(env=env)


# -- AutoRLPipeline ----------------------------------------------------------------------------------------
@pytest.mark.slow
def test_auto_rl_pipeline_picks_the_best_pipeline():
    metric = discounted_reward()

    def pipe(name, n_samples):
        return OfflineRLPipeline(list_of_block_objects=[data_gen(metric, n_samples=n_samples), fqi(metric)],
                                 eval_metric=metric, obj_name=name, verbosity=0)

    tuner_blocks_dict = {
        'genetic': TunerGenetic(block_to_opt=pipe('pipe_a', 200), eval_metric=metric,
                                input_loader=LoadSameEnv(obj_name='same_env'), obj_name='genetic_pipe_a', n_agents=2,
                                n_generations=1, n_holdout_seeds=0, create_heatmap=False, progress=False, verbosity=0),
        'optuna': TunerOptuna(block_to_opt=pipe('pipe_b', 250), eval_metric=metric,
                              input_loader=LoadSameEnv(obj_name='same_env'), obj_name='optuna_pipe_b', n_trials=2,
                              n_holdout_seeds=0, create_heatmap=False, progress=False, verbosity=0)}
    auto = AutoRLPipeline(eval_metric=metric, obj_name='auto_rl', online_task=False, seeder=2,
                          tuner_blocks_dict=tuner_blocks_dict, log_mode='console', checkpoint_log_path=None,
                          verbosity=0, n_jobs=1, job_type='process')
    assert auto.works_on_offline_rl and not auto.works_on_online_rl and auto.is_parametrised is False
    assert set(auto.tuner_blocks_dict_upon_instantiation) == {'genetic', 'optuna'}
    assert auto.pre_learn_check(env=car_on_hill()) is True
    out = auto.learn(env=car_on_hill())
    assert out.policy is not None and finite(out.policy_eval['eval_mean'])
    params = auto.get_params()
    assert set(params) == {'genetic', 'optuna'} and params['genetic'] is not auto.tuner_blocks_dict['genetic']
