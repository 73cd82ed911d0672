"""Scripts in ARLO's own style: each tuner with each input loader, AutoModelGeneration inside an online pipeline,
feature engineering with a custom wrapper, and a custom BaseEnvironment subclass.  Only the imports
(``from ARLO.xxx import Y`` -> ``from arlo_dag import Y`` / ``from stages import Y``) and budgets are changed."""

import numpy as np
import pandas as pd
import pytest
from mushroom_rl.utils.spaces import Box, Discrete

from arlo_dag import (
    AutoModelGeneration,
    BaseEnvironment,
    BaseObservationWrapper,
    BlockOutput,
    Capabilities,
    FeatureEngineering,
    Integer,
    LoadSameEnv,
    OfflineRLPipeline,
    OnlineRLPipeline,
    Real,
    TDError,
    TunerGenetic,
    TunerOptuna,
    stage,
)
from stages import BaseCartPole, FeatureEngineeringIdentity, ModelGenerationMushroomOnlineDQN
from tests.compat import arlo_style
from tests.compat.arlo_style import car_on_hill, car_on_hill_data, data_gen, discounted_reward, finite, fqi, tiny_dqn


def _problem(loader_name):
    """(block_to_opt, eval_metric, input_loader, tune kwargs) for one input loader, as an ARLO script sets it up."""
    env = car_on_hill()
    if loader_name == 'LoadSameEnv':  # online-style: the whole offline pipeline is learnt from the env
        metric = discounted_reward()
        block = OfflineRLPipeline(list_of_block_objects=[data_gen(metric, 200), fqi(metric)], eval_metric=metric,
                                  obj_name='fqi_pipeline', verbosity=0)
        return block, metric, LoadSameEnv(obj_name='same_env'), {'env': env}
    data = car_on_hill_data(300)
    with_env = loader_name.endswith('AndEnv')
    metric = discounted_reward() if with_env else TDError(obj_name='td_error', verbosity=0)
    block = fqi(metric)
    if loader_name.startswith('LoadDifferentSize'):
        block.n_train_samples = Integer(hp_name='n_train_samples', current_actual_value=150, obj_name='n_train_samples',
                                        range_of_values=[100, 250], to_mutate=True)
    loader = arlo_style.input_loader(loader_name, **{
        'LoadSameTrainData': {'obj_name': 'same_data'},
        'LoadUniformSubSampleWithReplacement': {'obj_name': 'subsample', 'single_split_length': 200},
        'LoadUniformSubSampleWithReplacementAndEnv': {'obj_name': 'subsample_env', 'single_split_length': 200},
        'LoadDifferentSizeForEachBlock': {'obj_name': 'diff_size'},
        'LoadDifferentSizeForEachBlockAndEnv': {'obj_name': 'diff_size_env'},
    }[loader_name])
    return block, metric, loader, {'train_data': data, **({'env': env} if with_env else {})}


def _tuner(cls, loader_name, tmp_path, obj_name, **kw):
    """(tuner, eval_metric, tune kwargs): a quiet tuner of class ``cls`` on one input loader's problem, logging
    under ``tmp_path/logs``; ``kw`` are the tuner's own arguments."""
    block, metric, loader, inputs = _problem(loader_name)
    tuner = cls(block_to_opt=block, eval_metric=metric, input_loader=loader, obj_name=obj_name, seeder=2,
                log_mode='console', checkpoint_log_path=str(tmp_path / 'logs'), verbosity=0, n_jobs=1,
                job_type='process', n_holdout_seeds=0, create_heatmap=False, progress=False, **kw)
    return tuner, metric, inputs


@pytest.mark.slow
@pytest.mark.parametrize('loader_name', arlo_style.INPUT_LOADERS)
def test_tuner_optuna_with_each_input_loader(loader_name, tmp_path):
    tuner, metric, inputs = _tuner(TunerOptuna, loader_name, tmp_path, 'tuner_optuna', output_save_periodicity=1,
                                   sampler='TPE', n_trials=2, max_time_seconds=120)
    assert tuner.is_metric_consistent_with_input_loader() is True
    best_agent, best_agent_eval = tuner.tune(**inputs)
    assert best_agent is not None and finite(best_agent_eval) and tuner.is_tune_successful
    trials = pd.read_csv(tmp_path / 'logs' / 'tuner_optuna' / 'trials.csv')
    assert len(trials) == 2 and (trials.status == 'complete').all()
    if loader_name.startswith('LoadDifferentSize'):
        assert best_agent.n_train_samples.current_actual_value in range(100, 251)


@pytest.mark.slow
@pytest.mark.parametrize('loader_name', arlo_style.INPUT_LOADERS)
def test_tuner_genetic_with_each_input_loader(loader_name, tmp_path):
    tuner, metric, inputs = _tuner(TunerGenetic, loader_name, tmp_path, 'tuner_genetic', output_save_periodicity=2,
                                   n_agents=2, n_generations=2, prob_point_mutation=0.5,
                                   tuning_mode='best_performant_elitism', pool_size=None)
    best_agent, best_agent_eval = tuner.tune(**inputs)
    assert best_agent is not None and finite(best_agent_eval) and tuner.is_tune_successful
    assert tuner.trial_number >= 3  # the first generation plus the mutated agents of the second
    trials = pd.read_csv(tmp_path / 'logs' / 'tuner_genetic' / 'trials.csv')
    better = trials.eval_mean.min() if isinstance(metric, TDError) else trials.eval_mean.max()
    assert best_agent_eval == pytest.approx(better)


@pytest.mark.slow
def test_auto_model_generation_inside_an_online_pipeline():
    metric = discounted_reward(n_episodes=2)
    env = BaseCartPole(obj_name='cartpole', horizon=30, verbosity=0)
    dqn = ModelGenerationMushroomOnlineDQN(eval_metric=metric, obj_name='dqn', verbosity=0, algo_params={
        'lr': Real(hp_name='lr', current_actual_value=1e-3, range_of_values=[1e-4, 1e-2], to_mutate=True,
                   obj_name='lr_dqn'),
        'batch_size': Integer(hp_name='batch_size', current_actual_value=16, range_of_values=[8, 32], to_mutate=True,
                              obj_name='batch_size_dqn'),
        'initial_replay_size': Integer(hp_name='initial_replay_size', current_actual_value=50, obj_name='irs_dqn'),
        'n_epochs': Integer(hp_name='n_epochs', current_actual_value=1, obj_name='n_epochs_dqn'),
        'n_steps': Integer(hp_name='n_steps', current_actual_value=60, obj_name='n_steps_dqn'),
        'n_steps_per_fit': Integer(hp_name='n_steps_per_fit', current_actual_value=1, obj_name='nspf_dqn')})
    tuner_dict = {'dqn_genetic': TunerGenetic(block_to_opt=dqn, eval_metric=metric,
                                              input_loader=LoadSameEnv(obj_name='same_env'), obj_name='dqn_genetic',
                                              n_agents=2, n_generations=1, n_holdout_seeds=0, create_heatmap=False,
                                              progress=False, verbosity=0)}
    auto = AutoModelGeneration(eval_metric=metric, obj_name='auto_model_generation', tuner_blocks_dict=tuner_dict,
                               verbosity=0)
    pipeline = OnlineRLPipeline(list_of_block_objects=[FeatureEngineeringIdentity(eval_metric=metric, obj_name='fe'),
                                                       auto], eval_metric=metric, obj_name='online_auto', verbosity=0)
    out = pipeline.learn(env=env)
    assert out.policy is not None and finite(out.policy_eval['eval_mean'])


# -- feature engineering with a custom wrapper ------------------------------------------------------------------
class ScaledObservation(BaseObservationWrapper):
    """A user's observation wrapper, as the ARLO reference says: call super().__init__(env), change the space, override
    observation()."""

    def __init__(self, env, scale=1.0):
        super().__init__(env)
        self.scale = float(scale)
        self.observation_space = Box(low=self.scale * env.observation_space.low,
                                     high=self.scale * env.observation_space.high)

    def observation(self, observation):
        return self.scale * np.asarray(observation)


@stage(version='1')
def scale_observations_stage(params, data, env, seed):
    new_data = None
    if data is not None:
        new_data = data.copy_with(states=params['scale'] * data.get_states(),
                                  next_states=params['scale'] * data.get_next_states())
    new_env = env.wrapped(ScaledObservation, scale=params['scale']) if env is not None else None
    return BlockOutput(obj_name=params['block_obj_name'], train_data=new_data, env=new_env)


class FeatureEngineeringScale(FeatureEngineering):
    capabilities = Capabilities(discrete_observations=False)
    stage_function = staticmethod(scale_observations_stage)

    def default_algo_params(self):
        return {'scale': Real(hp_name='scale', current_actual_value=2.0, range_of_values=[0.5, 4.0], to_mutate=True,
                              obj_name=f'scale_{self.obj_name}')}


@pytest.mark.slow
def test_feature_engineering_with_a_custom_wrapper_in_online_and_offline_pipelines():
    metric = discounted_reward(n_episodes=2)
    env = BaseCartPole(obj_name='cartpole', horizon=30, verbosity=0)
    dqn = tiny_dqn(metric, n_steps=60)
    online = OnlineRLPipeline(list_of_block_objects=[FeatureEngineeringScale(eval_metric=metric, obj_name='scale'),
                                                     dqn], eval_metric=metric, obj_name='scaled_online', verbosity=0)
    out = online.learn(env=env)
    assert np.allclose(out.env.observation_space.high, 2.0 * env.observation_space.high)
    assert finite(out.policy_eval['eval_mean'])
    offline = OfflineRLPipeline(list_of_block_objects=[data_gen(metric, 200), FeatureEngineeringScale(
        eval_metric=metric, obj_name='scale'), fqi(metric)], eval_metric=metric, obj_name='scaled_offline', verbosity=0)
    out = offline.learn(env=car_on_hill())
    assert np.abs(out.train_data.get_states()[:, 0]).max() > 1.0  # CarOnHill positions are in [-1, 1]
    assert finite(out.policy_eval['eval_mean'])
    # the custom block is tunable like any other
    tuner = TunerOptuna(block_to_opt=offline, eval_metric=metric, input_loader=LoadSameEnv(obj_name='same'),
                        obj_name='tune_scale', n_trials=2, n_holdout_seeds=0, create_heatmap=False, progress=False,
                        verbosity=0)
    best, best_eval = tuner.tune(env=car_on_hill())
    assert best is not None and finite(best_eval)


# -- a custom BaseEnvironment subclass ------------------------------------------------------------------------------
class Corridor(BaseEnvironment):
    """A user's environment in ARLO's style: MushroomRL spaces, reset(state=None), numpy-array actions, local_prng."""

    def __init__(self, obj_name, length=5, seeder=2, log_mode='console', checkpoint_log_path=None, verbosity=3,
                 n_jobs=1, job_type='process'):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type)
        self.length = length
        self.observation_space = Box(low=np.zeros(1), high=np.array([float(length)]))
        self.action_space = Discrete(2)
        self.gamma = 0.9
        self.horizon = 20
        self.position = 0.0

    def step(self, action):
        action = action[0]  # 'extract the number at the top of the method step()' (the ARLO reference, 'On environments')
        move = 1.0 if action == 1 else -1.0
        if self.local_prng.uniform() < 0.1:
            move = -move
        self.position = float(np.clip(self.position + move, 0, self.length))
        absorbing = self.position >= self.length
        return np.array([self.position]), (1.0 if absorbing else -0.1), absorbing, {}

    def reset(self, state=None):
        self.position = 0.0 if state is None else float(np.ravel(state)[0])
        return np.array([self.position])

    def render(self, mode='human'):
        pass

    def seed(self, seed=None):
        self.set_local_prng(new_seeder=seed)


@pytest.mark.slow
def test_custom_base_environment_in_offline_pipeline_tuner_and_online_block():
    metric = discounted_reward(n_episodes=3)
    env = Corridor(obj_name='corridor', verbosity=0)
    pipeline = OfflineRLPipeline(list_of_block_objects=[data_gen(metric, 300), fqi(metric)], eval_metric=metric,
                                 obj_name='corridor_fqi', verbosity=0)
    out = pipeline.learn(env=env)
    assert out.train_data.get_states().max() <= 5.0 and finite(out.policy_eval['eval_mean'])
    assert out.env.observation_space.high[0] == 5.0
    tuner = TunerGenetic(block_to_opt=pipeline, eval_metric=metric, input_loader=LoadSameEnv(obj_name='same'),
                         obj_name='corridor_genetic', n_agents=2, n_generations=1, n_holdout_seeds=0,
                         create_heatmap=False, progress=False, verbosity=0)
    best, best_eval = tuner.tune(env=env)
    assert best is not None and finite(best_eval)
    dqn = tiny_dqn(metric, n_steps=40, initial_replay_size=30, batch_size=8)
    res = dqn.learn(env=env)
    assert res.policy is not None and finite(res.policy_eval['eval_mean'])
