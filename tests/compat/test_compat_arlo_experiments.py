"""ARLO's own experiment scripts, end to end at a few hundred steps: DDPG on HalfCheetah tuned by the
genetic tuner (its algo_params with 'policy_class', its own networks), a custom environment written
against the classic gym API through FQI (as ARLO's Dam scripts, and through GymEnvironment), and a
genetic SAC tuning on a 2-d LQG.  As in ARLO's scripts, only the imports and the budgets are changed."""

import pathlib
import runpy
import shutil
import sys
from unittest import mock

import matplotlib
import numpy as np
import pytest
import torch
import torch.nn as nn
import torch.nn.functional as F
import torch.optim as optim
from mushroom_rl.policy import OrnsteinUhlenbeckPolicy
from mushroom_rl.utils.spaces import Box, Discrete
from sklearn.ensemble import ExtraTreesRegressor

from arlo_dag import (
    AutoModelGeneration,
    BaseEnvironment,
    Categorical,
    DiscountedReward,
    GymEnvironment,
    Integer,
    LoadSameEnv,
    OfflineRLPipeline,
    OnlineRLPipeline,
    Real,
    TunerGenetic,
    load_tuning,
)
from stages import (
    LQG,
    BaseHalfCheetah,
    DataGenerationRandomUniformPolicy,
    ModelGenerationMushroomOfflineFQI,
    ModelGenerationMushroomOnlineDDPG,
    ModelGenerationMushroomOnlineSAC,
)
from tests.compat.arlo_style import finite


class CriticNetwork(nn.Module):  # ARLO's HalfCheetah and LQG scripts define these (128 units there, 16 here)
    def __init__(self, input_shape, output_shape, **kwargs):
        super().__init__()
        self.hlin = nn.Linear(input_shape[-1], 16)
        self.hlout = nn.Linear(16, output_shape[0])

    def forward(self, state, action, **kwargs):
        h = F.relu(self.hlin(torch.cat((state.float(), action.float()), dim=1)))
        return torch.squeeze(self.hlout(h))


class ActorNetwork(nn.Module):
    def __init__(self, input_shape, output_shape, **kwargs):
        super().__init__()
        self.hlin = nn.Linear(input_shape[-1], 16)
        self.hlout = nn.Linear(16, output_shape[0])

    def forward(self, state, **kwargs):
        return self.hlout(F.relu(self.hlin(torch.squeeze(state, 1).float())))


def metric(name, n_episodes=2, batch=False):
    return DiscountedReward(obj_name=name, n_episodes=n_episodes, batch=batch, verbosity=0)


@pytest.mark.slow
@pytest.mark.mujoco
def test_ddpg_on_half_cheetah_as_in_arlo_experiments(tmp_path):
    my_env = BaseHalfCheetah(obj_name='my_env', gamma=1, horizon=20, verbosity=0)
    my_env.seed(2)
    dict_of_params = {
        'policy_class': Categorical(hp_name='policy_class', obj_name='policy_class_ddpg',
                                    current_actual_value=OrnsteinUhlenbeckPolicy, seeder=2),
        'sigma': Real(hp_name='sigma', current_actual_value=0.2, obj_name='sigma_ddpg', seeder=2),
        'theta': Real(hp_name='theta', current_actual_value=0.15, obj_name='theta_ddpg', seeder=2),
        'dt': Real(hp_name='dt', current_actual_value=1e-2, obj_name='dt_ddpg', seeder=2),
        'actor_network': Categorical(hp_name='actor_network', obj_name='actor_network_ddpg',
                                     current_actual_value=ActorNetwork),
        'actor_class': Categorical(hp_name='actor_class', obj_name='actor_class_ddpg', current_actual_value=optim.Adam),
        'actor_lr': Real(hp_name='actor_lr', obj_name='actor_lr_ddpg', current_actual_value=1e-4,
                         range_of_values=[1e-5, 1e-2], to_mutate=True),
        'critic_network': Categorical(hp_name='critic_network', obj_name='critic_network_ddpg',
                                      current_actual_value=CriticNetwork),
        'critic_class': Categorical(hp_name='critic_class', obj_name='critic_class_ddpg', current_actual_value=optim.Adam),
        'critic_lr': Real(hp_name='critic_lr', obj_name='critic_lr_ddpg', current_actual_value=1e-3,
                          range_of_values=[1e-5, 1e-2], to_mutate=True),
        'loss': Categorical(hp_name='loss', obj_name='loss_ddpg', current_actual_value=F.mse_loss),
        'batch_size': Integer(hp_name='batch_size', obj_name='batch_size_ddpg', current_actual_value=16,
                              range_of_values=[8, 16], to_mutate=True),
        'initial_replay_size': Integer(hp_name='initial_replay_size', current_actual_value=40, range_of_values=[20, 60],
                                       to_mutate=True, obj_name='initial_replay_size_ddpg'),
        'max_replay_size': Integer(hp_name='max_replay_size', current_actual_value=1000000,
                                   range_of_values=[10000, 1500000], to_mutate=True, obj_name='max_replay_size_ddpg'),
        'tau': Real(hp_name='tau', current_actual_value=0.001, obj_name='tau_ddpg'),
        'policy_delay': Integer(hp_name='policy_delay', current_actual_value=1, obj_name='policy_delay_ddpg'),
        'n_epochs': Integer(hp_name='n_epochs', current_actual_value=1, range_of_values=[1, 2], to_mutate=True,
                            obj_name='n_epochs_ddpg'),
        'n_steps': Integer(hp_name='n_steps', current_actual_value=40, range_of_values=[20, 60], to_mutate=True,
                           obj_name='n_steps_ddpg'),
        'n_steps_per_fit': Integer(hp_name='n_steps_per_fit', current_actual_value=5, range_of_values=[1, 10],
                                   to_mutate=True, obj_name='n_steps_per_fit_ddpg'),
        'n_episodes': Integer(hp_name='n_episodes', current_actual_value=None, obj_name='n_episodes_ddpg'),
        'n_episodes_per_fit': Integer(hp_name='n_episodes_per_fit', current_actual_value=None,
                                      obj_name='n_episodes_per_fit_ddpg'),
    }
    my_ddpg = ModelGenerationMushroomOnlineDDPG(eval_metric=metric('ddpg_metric'), obj_name='my_ddpg',
                                                regressor_type='generic_regressor', n_jobs=1, seeder=2, verbosity=0,
                                                algo_params=dict_of_params, deterministic_output_policy=True)
    tuner = TunerGenetic(block_to_opt=my_ddpg, n_agents=2, n_generations=1, n_jobs=1, job_type='thread', seeder=2,
                         eval_metric=metric('discounted_rew_genetic_algo'), input_loader=LoadSameEnv(obj_name='env'),
                         obj_name='genetic_algo', prob_point_mutation=0.5, output_save_periodicity=1,
                         tuning_mode='no_elitism', pool_size=None, checkpoint_log_path=str(tmp_path), verbosity=0,
                         create_heatmap=False, n_holdout_seeds=0, progress=False)
    auto = AutoModelGeneration(eval_metric=metric('discounted_rew_auto_model_gen'), obj_name='auto_model_gen',
                               tuner_blocks_dict={'genetic_tuner': tuner}, verbosity=0)
    my_pipeline = OnlineRLPipeline(list_of_block_objects=[auto], eval_metric=metric('pipeline_metric', batch=True),
                                   obj_name='OnlinePipeline', verbosity=0)
    out = my_pipeline.learn(env=my_env, progress=False)
    assert out.policy is not None and finite(out.policy_eval['eval_mean'])
    # what ARLO's plotting script reads: every tuned agent with its generation, and the best agent's parameters
    run = load_tuning(str(tmp_path / 'genetic_algo'))
    assert len(run.trials) == 2 and set(run.trials['generation']) == {0}
    for agent in run.agents().values():
        params = agent.get_params()
        assert params['policy'].current_actual_value is OrnsteinUhlenbeckPolicy  # 'policy_class', as ARLO names it
        assert {'actor_lr', 'critic_lr', 'batch_size', 'initial_replay_size', 'n_steps'} <= set(params)
    assert run.load_best_agent().get_params()['actor_network'].current_actual_value is ActorNetwork
    # ARLO's plotting script itself, with its imports changed, on the agents folder; it reads the best agent under
    # the name its user saved it as
    agents_dir = tmp_path / 'genetic_algo' / 'agents'
    shutil.copy(tmp_path / 'genetic_algo' / 'best_agent.pkl', agents_dir / 'my_best_agent.pkl')
    matplotlib.use('Agg')  # plt.show() draws nothing
    with mock.patch.object(sys, 'argv', ['plotter.py', str(agents_dir)]):
        plotter = runpy.run_path(str(pathlib.Path(__file__).with_name('arlo_plotter.py')), run_name='__main__')
    assert len(plotter['agents_pop']) == 2 and plotter['gens_order'] == [0, 0]
    assert [list(d)[0] for d in plotter['ordered_dataset'][0]] == ['actor_lr', 'critic_lr', 'batch_size',
                                                                  'initial_replay_size', 'max_replay_size',
                                                                  'n_epochs', 'n_steps', 'n_steps_per_fit']


# -- a custom environment written against the classic gym API, through FQI ----------------------------------
def _dam_classes(gym):
    class Dam(gym.Env):
        """ARLO's Dam, shortened: a classic gym.Env (MushroomRL spaces, 4-tuple step, reset -> observation)."""

        def set_local_prng(self, new_seeder):
            self.local_prng = np.random.default_rng(new_seeder)

        def __init__(self, alpha=0.3, beta=0.7):
            self.local_prng = np.random.default_rng(2)
            self.horizon, self.gamma = 30, 0.999
            self.DEMAND, self.FLOODING, self.MIN_STORAGE, self.MAX_STORAGE = 10.0, 300.0, 50.0, 500.0
            x = np.arange(360)
            self.INFLOW_MEAN = (np.sin(x * 3 * np.pi / 359) + 0.5) * 8 + 4
            self.INFLOW_STD, self.ALPHA, self.BETA = 2.0, alpha, beta
            self.action_space = Discrete(8)
            self.observation_space = Box(low=np.array([0, 1]), high=np.array([np.inf, 360]))

        def step(self, action):
            action = float([0, 3, 5, 7, 10, 15, 20, 30][action[0]])
            storage, day = self.state
            action = min(max(action, max(storage - self.MAX_STORAGE, 0.0)), max(storage - self.MIN_STORAGE, 0.0))
            inflow = self.INFLOW_MEAN[int(day - 1)] + self.local_prng.normal() * self.INFLOW_STD
            reward = (self.ALPHA * -max(storage - self.FLOODING, 0.0) / 4
                      + self.BETA * -max(self.DEMAND - action, 0.0) ** 2)
            self.state = [max(storage + inflow - action, 0.0), day + 1 if day < 360 else 1]
            return np.array(self.state), reward, False, {}

        def reset(self, state=None):
            self.state = [self.local_prng.uniform(self.MIN_STORAGE, self.MAX_STORAGE),
                          np.array([1, 120, 240])[self.local_prng.integers(low=0, high=3)]]
            return np.array(self.state)

    class myDam(BaseEnvironment):  # noqa: N801 - ARLO's script's name
        def __init__(self, obj_name, seeder=2, log_mode='console', checkpoint_log_path=None, verbosity=3, n_jobs=1,
                     job_type='process'):
            super().__init__(obj_name, seeder, log_mode, checkpoint_log_path, verbosity, n_jobs, job_type)
            self.dam_env = Dam()
            self.observation_space = self.dam_env.observation_space
            self.action_space = self.dam_env.action_space
            self.horizon, self.gamma = self.dam_env.horizon, self.dam_env.gamma

        def set_local_prng(self, new_seeder):
            self.dam_env.set_local_prng(new_seeder)

        def seed(self, seeder):
            self.set_local_prng(new_seeder=seeder)

        def step(self, action):
            return self.dam_env.step(action=action)

        def reset(self, state=None):
            return self.dam_env.reset()

    return Dam, myDam


def _fqi_pipeline():
    params = {'approximator': Categorical(hp_name='approximator', obj_name='approximator_fqi',
                                          current_actual_value=ExtraTreesRegressor),
              'n_iterations': Integer(hp_name='n_iterations', current_actual_value=3, obj_name='fqi_n_iterations'),
              'n_estimators': Integer(hp_name='n_estimators', current_actual_value=5, obj_name='fqi_n_estimators'),
              'criterion': Categorical(hp_name='criterion', current_actual_value='squared_error', obj_name='criterion'),
              'min_samples_split': Integer(hp_name='min_samples_split', current_actual_value=10,
                                           obj_name='min_samples_split'),
              'n_jobs': Integer(obj_name='n_jobs', hp_name='n_jobs', current_actual_value=1)}
    m = metric('dam_metric', n_episodes=2, batch=True)
    data_gen = DataGenerationRandomUniformPolicy(eval_metric=m, obj_name='data_gen', verbosity=0, algo_params={
        'n_samples': Integer(obj_name='n_samples_data_gen', hp_name='n_samples', current_actual_value=300)})
    fqi = ModelGenerationMushroomOfflineFQI(eval_metric=m, obj_name='model_gen_fqi', regressor_type='action_regressor',
                                            algo_params=params, verbosity=0)
    return OfflineRLPipeline(list_of_block_objects=[data_gen, fqi], eval_metric=m, obj_name='dam_pipeline',
                             verbosity=0)


@pytest.mark.slow
def test_classic_gym_dam_through_fqi_as_in_arlo_experiments():
    gym = pytest.importorskip('gym')
    _, myDam = _dam_classes(gym)  # noqa: N806
    pipeline = _fqi_pipeline()
    out = pipeline.learn(env=myDam(obj_name='my_dam', verbosity=0), progress=False)
    assert len(out.train_data) == 300 and finite(out.policy_eval['eval_mean'])
    again = _fqi_pipeline()
    again.learn(env=myDam(obj_name='my_dam', verbosity=0), progress=False)
    blocks = {r.name.split(':', 1)[1]: r.status for r in again.last_run.records}
    assert blocks['data_gen'] == blocks['model_gen_fqi'] == 'hit'  # the classic gym environment has a stable key
    # dam.py's standalone data generation: the type assigned, then pre_learn_check and learn on the environment
    my_dam = myDam(obj_name='my_dam', verbosity=0)
    data_gen = DataGenerationRandomUniformPolicy(eval_metric=metric('data_gen'), obj_name='data_gen', verbosity=0,
                                                 algo_params={'n_samples': Integer(obj_name='n_samples_data_gen',
                                                                                   hp_name='n_samples',
                                                                                   current_actual_value=200)})
    data_gen.pipeline_type = 'offline'
    data_gen.pre_learn_check(env=my_dam)
    out_data_gen = data_gen.learn(env=my_dam, progress=False)
    assert len(out_data_gen.train_data) == 200 and data_gen.pipeline_type == 'offline'


def test_classic_gym_environment_with_gym_spaces_through_fqi():
    gym = pytest.importorskip('gym')
    pytest.importorskip('shimmy')

    class Chain(gym.Env):  # the classic API with gym.spaces, wrapped by GymEnvironment through shimmy
        def __init__(self):
            self.observation_space = gym.spaces.Box(low=np.zeros(1), high=np.full(1, 6.0), dtype=np.float64)
            self.action_space = gym.spaces.Discrete(2)
            self.rng, self.s = np.random.default_rng(0), 0

        def seed(self, seed=None):  # the classic gym seeding method
            self.rng = np.random.default_rng(seed)
            return [seed]

        def reset(self):
            self.s = int(self.rng.integers(0, 5))
            return np.array([self.s], dtype=float)

        def step(self, action):
            self.s = int(np.clip(self.s + (1 if action == 1 else -1), 0, 6))
            return np.array([self.s], dtype=float), float(self.s == 6), self.s == 6, {}

    env = GymEnvironment('chain', env=Chain(), gamma=0.9, horizon=15, verbosity=0)
    out = _fqi_pipeline().learn(env=env, progress=False)
    assert env.api == 'gym-v21' and finite(out.policy_eval['eval_mean'])


# -- a genetic SAC tuning on LQG ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_genetic_sac_tuning_on_lqg_as_in_arlo_experiments():
    A, B = np.array([[1, 0], [0, 1]]), np.array([[1, 0, 0], [0, 0, 1]])
    my_lqg = LQG(obj_name='lqg', A=A, B=B, Q=0.7 * np.eye(2), R=0.3 * np.eye(3), max_pos=3.5, max_action=3.5,
                 env_noise=0.1 * np.eye(2), controller_noise=0 * 1e-4 * np.eye(3), seeder=2, horizon=10, gamma=0.9,
                 verbosity=0)
    sac_params = {
        'actor_network_mu': Categorical(hp_name='actor_network_mu', obj_name='mu', current_actual_value=ActorNetwork),
        'actor_network_sigma': Categorical(hp_name='actor_network_sigma', obj_name='sigma',
                                           current_actual_value=ActorNetwork),
        'actor_class': Categorical(hp_name='actor_class', obj_name='actor_class_sac', current_actual_value=optim.Adam),
        'actor_lr': Categorical(hp_name='actor_lr', obj_name='actor_lr_sac', current_actual_value=1e-2,
                                possible_values=[1e-5, 1e-4, 1e-3, 1e-2], to_mutate=True),
        'critic_network': Categorical(hp_name='critic_network', obj_name='critic_network_sac',
                                      current_actual_value=CriticNetwork),
        'critic_class': Categorical(hp_name='critic_class', obj_name='critic_class_sac', current_actual_value=optim.Adam),
        'critic_lr': Categorical(hp_name='critic_lr', obj_name='critic_lr_sac', current_actual_value=1e-2,
                                 possible_values=[1e-5, 1e-4, 1e-3, 1e-2], to_mutate=True),
        'loss': Categorical(hp_name='loss', obj_name='loss_sac', current_actual_value=F.mse_loss),
        'batch_size': Categorical(hp_name='batch_size', obj_name='batch_size_sac', current_actual_value=8,
                                  possible_values=[8, 16], to_mutate=True),
        'initial_replay_size': Categorical(hp_name='initial_replay_size', current_actual_value=20,
                                           possible_values=[10, 20], to_mutate=True, obj_name='irs_sac'),
        'max_replay_size': Categorical(hp_name='max_replay_size', current_actual_value=10000,
                                       possible_values=[3000, 10000], to_mutate=True, obj_name='mrs_sac'),
        'warmup_transitions': Categorical(hp_name='warmup_transitions', current_actual_value=10,
                                          possible_values=[5, 10], to_mutate=True, obj_name='warmup_sac'),
        'tau': Categorical(hp_name='tau', current_actual_value=0.005, obj_name='tau_sac'),
        'lr_alpha': Categorical(hp_name='lr_alpha', current_actual_value=1e-3, obj_name='lr_alpha_sac',
                                possible_values=[1e-5, 1e-4, 1e-3], to_mutate=True),
        'log_std_min': Real(hp_name='log_std_min', current_actual_value=-20, obj_name='log_std_min_sac'),
        'log_std_max': Real(hp_name='log_std_max', current_actual_value=3, obj_name='log_std_max_sac'),
        'target_entropy': Real(hp_name='target_entropy', current_actual_value=None, obj_name='target_entropy_sac'),
        'n_epochs': Integer(hp_name='n_epochs', current_actual_value=1, range_of_values=[1, 2], to_mutate=True,
                            obj_name='n_epochs'),
        'n_steps': Integer(hp_name='n_steps', current_actual_value=None, obj_name='n_steps'),
        'n_steps_per_fit': Integer(hp_name='n_steps_per_fit', current_actual_value=None, obj_name='n_steps_per_fit'),
        'n_episodes': Integer(hp_name='n_episodes', current_actual_value=3, range_of_values=[2, 4], to_mutate=True,
                              obj_name='n_episodes'),
        'n_episodes_per_fit': Integer(hp_name='n_episodes_per_fit', current_actual_value=1, range_of_values=[1, 2],
                                      to_mutate=True, obj_name='n_episodes_per_fit'),
    }
    my_sac = ModelGenerationMushroomOnlineSAC(eval_metric=metric('sac_metric'), obj_name='my_sac', n_jobs=1, seeder=2,
                                              regressor_type='generic_regressor', algo_params=sac_params,
                                              deterministic_output_policy=False, verbosity=0)
    tuner = TunerGenetic(block_to_opt=my_sac, n_agents=2, n_generations=2, n_jobs=1, job_type='thread', seeder=2,
                         eval_metric=metric('discounted_rew_genetic_algo'), input_loader=LoadSameEnv(obj_name='env'),
                         obj_name='genetic_algo', prob_point_mutation=0.5, output_save_periodicity=1,
                         tuning_mode='no_elitism', verbosity=0, create_heatmap=False, n_holdout_seeds=0, progress=False)
    auto = AutoModelGeneration(eval_metric=metric('auto'), obj_name='auto_model_gen',
                               tuner_blocks_dict={'genetic_tuner': tuner}, verbosity=0)
    pipeline = OnlineRLPipeline(list_of_block_objects=[auto], eval_metric=metric('pipeline_metric'),
                                obj_name='OnlinePipeline', verbosity=0)
    out = pipeline.learn(env=my_lqg, progress=False)
    assert out.policy is not None and finite(out.policy_eval['eval_mean'])
    assert np.shape(out.policy.draw_action(np.zeros(2))) == (3,)
