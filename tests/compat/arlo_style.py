"""Small ARLO-style building blocks shared by the compat tests (tiny budgets, fixed seeds)."""

import numpy as np
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import Parameter
from sklearn.ensemble import ExtraTreesRegressor

import arlo_dag
from arlo_dag import Categorical, DiscountedReward, Integer
from stages import (
    LQG,
    BaseCarOnHill,
    DataGenerationRandomUniformPolicy,
    ModelGenerationMushroomOfflineFQI,
    ModelGenerationMushroomOnlineDQN,
)

#: ARLO's six input loaders, by class name, in the order its documentation lists them.
INPUT_LOADERS = ('LoadSameEnv', 'LoadSameTrainData', 'LoadUniformSubSampleWithReplacement',
                 'LoadUniformSubSampleWithReplacementAndEnv', 'LoadDifferentSizeForEachBlock',
                 'LoadDifferentSizeForEachBlockAndEnv')


def input_loader(name, **kw):
    """The input loader of class ``name`` (one of :data:`INPUT_LOADERS`), taken from the top level as an ARLO
    script imports it, built with the keyword arguments ``kw``."""
    return getattr(arlo_dag, name)(**kw)


def car_on_hill(horizon=50):
    return BaseCarOnHill(obj_name='car_on_hill', horizon=horizon, gamma=0.95, verbosity=0)


def small_lqg():
    return LQG(obj_name='lqg', A=np.eye(1), B=np.eye(1), Q=np.eye(1), R=0.1 * np.eye(1), max_pos=3.0,
               max_action=3.0, env_noise=0.01 * np.eye(1), controller_noise=0.01 * np.eye(1), horizon=10, gamma=0.9,
               verbosity=0)


def discounted_reward(n_episodes=2, batch=True):
    return DiscountedReward(obj_name='discounted_reward', n_episodes=n_episodes, batch=batch, verbosity=0)


def data_gen(metric, n_samples=300, obj_name='data_gen'):
    return DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name=obj_name, verbosity=0, algo_params={
        'n_samples': Integer(hp_name='n_samples', current_actual_value=n_samples, obj_name='n_samples_data_gen')})


def fqi_algo_params(n_estimators=4, n_iterations=3, tunable=True):
    """An FQI algo_params dict as ARLO experiment scripts write it (policy, approximator and its keywords)."""
    return {
        'policy': Categorical(hp_name='policy', obj_name='policy_fqi',
                              current_actual_value=EpsGreedy(epsilon=Parameter(value=0.))),
        'approximator': Categorical(hp_name='approximator', obj_name='approximator_fqi',
                                    current_actual_value=ExtraTreesRegressor),
        'n_iterations': Integer(hp_name='n_iterations', obj_name='n_iterations_fqi', current_actual_value=n_iterations,
                                range_of_values=[1, 5], to_mutate=tunable),
        'n_estimators': Integer(hp_name='n_estimators', obj_name='n_estimators_fqi', current_actual_value=n_estimators,
                                range_of_values=[2, 8], to_mutate=tunable),
        'min_samples_split': Integer(hp_name='min_samples_split', obj_name='min_samples_split_fqi',
                                     current_actual_value=2, range_of_values=[2, 10], to_mutate=tunable),
        'random_state': Integer(hp_name='random_state', obj_name='random_state_fqi', current_actual_value=3),
        'n_jobs': Integer(hp_name='n_jobs', obj_name='n_jobs_fqi', current_actual_value=1),
    }


def fqi(metric, obj_name='fqi', **kw):
    return ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name=obj_name, verbosity=0,
                                             algo_params=fqi_algo_params(**kw))


def tiny_dqn(metric, n_steps=100, initial_replay_size=50, batch_size=16):
    """A DQN block with a tiny budget: one epoch of ``n_steps`` steps, a fit per step."""
    return ModelGenerationMushroomOnlineDQN(eval_metric=metric, obj_name='dqn', verbosity=0, algo_params={
        'initial_replay_size': Integer(hp_name='initial_replay_size', current_actual_value=initial_replay_size,
                                       obj_name='irs'),
        'batch_size': Integer(hp_name='batch_size', current_actual_value=batch_size, obj_name='bs'),
        'n_epochs': Integer(hp_name='n_epochs', current_actual_value=1, obj_name='ne'),
        'n_steps': Integer(hp_name='n_steps', current_actual_value=n_steps, obj_name='ns'),
        'n_steps_per_fit': Integer(hp_name='n_steps_per_fit', current_actual_value=1, obj_name='nspf')})


def car_on_hill_data(n_samples=400):
    """A TabularDataSet drawn from CarOnHill by ARLO's random uniform policy."""
    metric = discounted_reward()
    return data_gen(metric, n_samples=n_samples).learn(env=car_on_hill()).train_data


def finite(x):
    return x is not None and bool(np.all(np.isfinite(np.asarray(x, dtype=float))))
