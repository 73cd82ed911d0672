"""The ARLO reference's BlockOutput, datasets, environments, BasePolicy, hyper-parameters, input loaders,
metrics and Tuner examples."""

import glob
import os

import numpy as np
import pytest
from mushroom_rl.core import MDPInfo
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import Parameter
from mushroom_rl.utils.spaces import Box, Discrete

from arlo_dag import (
    BaseActionWrapper,
    BaseEnvironment,
    BaseObservationWrapper,
    BasePolicy,
    BaseRewardWrapper,
    BlockOutput,
    Categorical,
    DiscountedReward,
    Integer,
    LoadSameEnv,
    LoadUniformSubSampleWithReplacementAndEnv,
    Real,
    SomeSpecificMetric,
    TabularDataSet,
    TDError,
    TimeSeriesRollingAverageDiscountedReward,
    TunerOptuna,
)
from stages import (
    LQG,
    BaseCarOnHill,
    BaseCartPole,
    BaseGridWorld,
    BaseHalfCheetah,
    BaseInvertedPendulum,
    BaseSwimmer,
)
from tests.compat import arlo_style
from tests.compat.arlo_style import car_on_hill, car_on_hill_data, data_gen, discounted_reward, finite, fqi
from tests.helpers.toys import SeriesEnv  # a sine wave's phase, the two members the time-series metric asks for


# -- BlockOutput -------------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_block_output_members_and_env_is_an_environment():
    data, env = car_on_hill_data(100), car_on_hill()
    empty = BlockOutput(obj_name='empty', seeder=2, log_mode='console', checkpoint_log_path=None, verbosity=3,
                        n_jobs=1, job_type='process', train_data=None, env=None, policy=None, policy_eval=None)
    assert empty.n_outputs == 0
    out = fqi(discounted_reward()).learn(train_data=data, env=env)
    assert out.policy is not None and out.n_outputs >= 2
    # BlockOutput.env is an environment
    assert out.env.observation_space.shape == (2,) and out.env.action_space.n == 2
    assert out.env.gamma == 0.95 and out.env.horizon == 50 and isinstance(out.env.info, MDPInfo)
    out.make_policy_deterministic()
    assert np.ravel(out.policy.draw_action(data.get_states()[0]))[0] in (0, 1)


# -- datasets -------------------------------------------------------------------------------------------------------
def _tabular(n=6, obs=None):
    rng = np.random.default_rng(0)
    states = rng.uniform(-1, 1, size=(n, 2))
    actions = rng.integers(2, size=(n, 1))
    dataset = TabularDataSet.arrays_as_data(states=states, actions=actions, rewards=rng.normal(size=n),
                                            next_states=states[::-1].copy(), absorbings=np.zeros(n, bool),
                                            lasts=np.arange(n) % 3 == 2)
    return TabularDataSet(dataset=dataset, observation_space=obs or Box(low=-np.ones(2), high=np.ones(2)),
                          action_space=Discrete(2), discrete_actions=True, discrete_observations=False, gamma=0.9,
                          horizon=3, obj_name='tabular', seeder=2, log_mode='console', checkpoint_log_path=None,
                          verbosity=3, n_jobs=1, job_type='process'), states


def test_tabular_dataset_methods():
    ds, states = _tabular()
    assert len(ds.dataset) == 6 and len(ds.dataset[0]) == 6  # s, a, r, s', absorbing, last
    parsed = ds.parse_data()
    assert len(parsed) == 6 and np.allclose(parsed[0], states)
    assert np.allclose(ds.get_states(), states) and ds.get_actions().shape[0] == 6
    assert ds.get_rewards().shape == (6,) and np.allclose(ds.get_next_states(), states[::-1])
    assert not ds.get_absorbing().any() and ds.get_episode_terminals().sum() == 2
    info = ds.info
    assert isinstance(info, MDPInfo) and info.gamma == 0.9 and info.horizon == 3
    assert ds.discrete_actions and not ds.discrete_observations


def test_dataset_and_observation_space_are_plain_members():
    # the reference treats them as members: assigning the new space first, then the new data, must work
    ds, _ = _tabular()
    new_states = np.ones((6, 3)) * 0.5
    new_dataset = TabularDataSet.arrays_as_data(states=new_states, actions=ds.get_actions(),
                                                rewards=ds.get_rewards(), next_states=new_states,
                                                absorbings=ds.get_absorbing(), lasts=ds.get_episode_terminals())
    ds.observation_space = Box(low=-np.ones(3), high=np.ones(3))
    ds.dataset = new_dataset
    assert ds.get_states().shape == (6, 3)
    other, _ = _tabular()  # and the other order
    other.dataset = new_dataset
    other.observation_space = Box(low=-np.ones(3), high=np.ones(3))
    assert other.get_next_states().shape == (6, 3)


# -- environments ------------------------------------------------------------------------------------------------------
class TwoStatesEnv(BaseEnvironment):
    """A custom environment written as the ARLO reference says (its environment base class and 'On environments')."""

    def __init__(self, obj_name, seeder=2, log_mode='console', checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type='process'):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type)
        self.observation_space = Box(low=np.zeros(1), high=np.ones(1))
        self.action_space = Discrete(2)
        self.gamma = 0.9
        self.horizon = 5
        self.x = np.zeros(1)

    def step(self, action):
        action = int(np.ravel(action)[0])  # actions arrive as numpy arrays
        self.x = np.array([float(action)])
        return self.x.copy(), float(action) + 0.01 * self.local_prng.normal(), False, {}

    def reset(self, state=None):
        self.x = np.zeros(1) if state is None else np.array(state, dtype=float)
        return self.x.copy()

    def render(self, mode='human'):
        pass

    def seed(self, seed=None):
        self.set_local_prng(new_seeder=seed)


def test_base_environment_methods():
    env = TwoStatesEnv(obj_name='two_states')
    assert env.reset(state=None).shape == (1,)
    obs, rew, done, info = env.step(np.array([1]))
    assert obs[0] == 1.0 and finite(rew) and done is False
    assert isinstance(env.info, MDPInfo) and env.info.horizon == 5
    assert env.unwrapped() is env
    env.set_params(params_dict={'gamma': 0.5})
    assert env.get_params(params_names=['gamma']) == {'gamma': 0.5}
    lqg = LQG(obj_name='lqg')
    assert lqg.observation_space.low[0] <= lqg.sample_from_box_observation_space()[0] <= lqg.observation_space.high[0]
    assert abs(lqg.sample_from_box_action_space()[0]) <= 1.0


class Doubled(BaseObservationWrapper):
    def __init__(self, env):
        super().__init__(env)
        self.observation_space = Box(low=2 * env.observation_space.low, high=2 * env.observation_space.high)

    def observation(self, observation):
        return 2 * observation


class Flipped(BaseActionWrapper):
    def action(self, action):
        return 1 - np.asarray(action)


class Bonus(BaseRewardWrapper):
    def reward(self, reward):
        return reward + 10.0


def test_observation_action_and_reward_wrappers():
    env = Bonus(Flipped(Doubled(TwoStatesEnv(obj_name='inner'))))
    assert env.observation_space.high[0] == 2.0 and env.gamma == 0.9 and env.horizon == 5
    obs, rew, _, _ = env.step(np.array([0]))  # flipped to 1, doubled, +10
    assert obs[0] == 2.0 and rew > 10.5
    assert isinstance(env.unwrapped(), TwoStatesEnv)
    assert env.reset()[0] == 0.0


def test_mushroom_environments():
    grid = BaseGridWorld(height=3, width=3, goal=(2, 2), obj_name='grid', seeder=2, log_mode='console',
                         checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type='process', start=(0, 0))
    assert grid.reset() is not None and grid.action_space.n == 4
    car = BaseCarOnHill(obj_name='car', seeder=2, horizon=100, gamma=0.95)
    assert (car.horizon, car.gamma) == (100, 0.95)
    pole = BaseCartPole(obj_name='pole', seeder=2, m=2, M=8, l=0.5, g=9.8, mu=1e-2, max_u=50, noise_u=10,
                        horizon=3000, gamma=0.95)
    assert pole.info.horizon == 3000 and pole.reset().shape[0] >= 2
    pend = BaseInvertedPendulum(obj_name='pend', seeder=2, m=1, l=1, g=9.8, mu=1e-2, max_u=5, horizon=5000,
                                gamma=0.99)
    obs, rew, _, _ = pend.step(pend.sample_from_box_action_space()) if pend.reset() is not None else (None,) * 4
    assert finite(obs) and finite(rew)


def test_lqg_reference_example_and_optimal_gain():
    env = LQG(obj_name='lqg', A=np.eye(1), B=np.eye(1), Q=np.eye(1), R=np.eye(1), max_pos=1.0, max_action=1.0,
              env_noise=np.eye(1), controller_noise=np.eye(1), horizon=10, gamma=0.9, seeder=2,
              log_mode='console', checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type='process')
    assert env.is_eval_phase is False
    assert np.allclose(env.reset(state=np.array([0.5])), [0.5])
    obs, rew, _, _ = env.step(np.array([0.0]))
    assert rew == pytest.approx(-0.25) and abs(obs[0]) <= 1.0
    env.seed(seed=5)
    assert env.seeder == 5
    K = env.get_optimal_K()
    assert K.shape == (1, 1) and -1 < K[0, 0] < 0
    # we follow the reference (the discounted problem): gamma changes the gain; ARLO's code ignores gamma
    far = LQG(obj_name='lqg_undiscounted', gamma=0.999).get_optimal_K()
    assert not np.isclose(far[0, 0], K[0, 0])


@pytest.mark.parametrize('is_scale,expected_std', [(False, np.sqrt(0.25)), (True, 0.25)])
def test_lqg_env_noise_reading(is_scale, expected_std):
    # env_noise is a covariance (reference) by default; env_noise_is_scale=True is ARLO's code: env_noise @ N(0, 1)
    env = LQG(obj_name='lqg', A=np.zeros((1, 1)), B=np.zeros((1, 1)), env_noise=0.25 * np.eye(1), max_pos=100.0,
              verbosity=0, env_noise_is_scale=is_scale)
    env.reset()
    draws = np.array([env.step(np.zeros(1))[0][0] for _ in range(4000)])
    assert np.std(draws) == pytest.approx(expected_std, rel=0.06)


@pytest.mark.mujoco
def test_mujoco_reference_examples():
    cheetah = BaseHalfCheetah(obj_name='cheetah', seeder=2, log_mode='console', checkpoint_log_path=None, verbosity=0,
                              n_jobs=1, job_type='process', gamma=0.99, horizon=3, xml_file='half_cheetah.xml',
                              forward_reward_weight=1.0, ctrl_cost_weight=0.1, reset_noise_scale=0.1,
                              exclude_current_positions_from_observation=True)
    swimmer = BaseSwimmer(obj_name='swimmer', seeder=2, verbosity=0, gamma=0.99, horizon=1000, xml_file='swimmer.xml',
                          forward_reward_weight=1.0, ctrl_cost_weight=1e-4, reset_noise_scale=0.1,
                          exclude_current_positions_from_observation=True)
    assert swimmer.info.gamma == 0.99 and swimmer.observation_space.shape == (8,)
    obs = cheetah.reset()
    assert obs.shape == cheetah.observation_space.shape == (17,)
    infos = [cheetah.step(cheetah.sample_from_box_action_space())[3] for _ in range(3)]
    # the reference sets done at the horizon; we report it in info (a deliberate difference, see COMPATIBILITY.md:
    # MushroomRL reads done as 'absorbing', which would stop bootstrapping at a time limit)
    assert infos[-1].get('horizon_reached') is True and not infos[0].get('horizon_reached')
    assert cheetah.n_steps == 3


# -- BasePolicy -------------------------------------------------------------------------------------------------------
def test_base_policy():
    eps = EpsGreedy(epsilon=Parameter(value=0.))
    policy = BasePolicy(policy=eps, regressor_type='action_regressor', approximator=None)
    assert policy.policy is eps and policy.regressor_type == 'action_regressor' and policy.approximator is None


# -- hyper-parameters --------------------------------------------------------------------------------------------------
def test_real_mutation_rules():
    real = Real(hp_name='lr', current_actual_value=0.5, obj_name='lr', seeder=2, log_mode='console',
                checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type='process', to_mutate=True,
                range_of_values=[0.1, 1.0], type_of_mutation='perturbation')
    assert real.block_owner_flag is None
    for _ in range(20):
        before = real.current_actual_value
        real.mutate(first_mutation=False)
        assert 0.8 * before - 1e-12 <= real.current_actual_value <= min(1.2 * before, 1.0) + 1e-12
    for _ in range(20):
        real.mutate(first_mutation=True)
        assert 0.1 <= real.current_actual_value <= 1.0
    full = Real(hp_name='x', current_actual_value=0.5, obj_name='x', to_mutate=True, range_of_values=[0.0, 100.0],
                type_of_mutation='mutation')
    seen = set()
    for _ in range(10):
        full.mutate(first_mutation=False)
        seen.add(full.current_actual_value > 1.0)
    assert True in seen  # 'mutation' samples the whole range


def test_integer_and_categorical_mutation():
    integer = Integer(hp_name='n', current_actual_value=100, obj_name='n', to_mutate=True, range_of_values=[1, 1000])
    for _ in range(20):
        before = integer.current_actual_value
        integer.mutate(first_mutation=False)
        assert isinstance(integer.current_actual_value, (int, np.integer))
        assert int(0.8 * before) <= integer.current_actual_value <= int(1.2 * before) + 1
    small = Integer(hp_name='k', current_actual_value=3, obj_name='k', to_mutate=True, range_of_values=[1, 10])
    values = set()
    for _ in range(30):
        small.mutate(first_mutation=False)
        values.add(small.current_actual_value)
    assert len(values) > 1  # the reference casts the window [0.8 v, 1.2 v] to int: a small value can still move
    cat = Categorical(hp_name='c', current_actual_value='a', obj_name='c', possible_values=['a', 'b', 'c'],
                      to_mutate=True)
    drawn = set()
    for _ in range(30):
        cat.mutate(first_mutation=False)
        drawn.add(cat.current_actual_value)
    assert drawn <= {'a', 'b', 'c'} and len(drawn) > 1


def test_current_actual_value_can_be_anything():
    assert Real(hp_name='target_entropy', current_actual_value=None, obj_name='te').current_actual_value is None
    assert Integer(hp_name='n_steps', current_actual_value=None, obj_name='ns').current_actual_value is None
    assert Categorical(hp_name='p', current_actual_value=EpsGreedy, obj_name='p').current_actual_value is EpsGreedy


# -- input loaders -----------------------------------------------------------------------------------------------------
def test_input_loaders():
    data, env = car_on_hill_data(120), car_on_hill()
    block = fqi(discounted_reward())
    block.n_train_samples = Integer(hp_name='n_train_samples', current_actual_value=70, obj_name='nts',
                                    range_of_values=[10, 100], to_mutate=True)
    cases = {  # the loader's keyword arguments besides obj_name, returns_dataset, returns_env, the datasets' size
        'LoadSameEnv': ({'seeder': 2, 'log_mode': 'console', 'checkpoint_log_path': None, 'verbosity': 3, 'n_jobs': 1,
                         'job_type': 'process'}, False, True, None),
        'LoadSameTrainData': ({}, True, False, 120),
        'LoadUniformSubSampleWithReplacement': ({'single_split_length': 50}, True, False, 50),
        'LoadUniformSubSampleWithReplacementAndEnv': ({'single_split_length': 40}, True, True, 40),
        'LoadDifferentSizeForEachBlock': ({}, True, False, 70),
        'LoadDifferentSizeForEachBlockAndEnv': ({}, True, True, 70),
    }
    assert tuple(cases) == arlo_style.INPUT_LOADERS  # each of ARLO's input loaders, once
    for name, (kw, returns_dataset, returns_env, size) in cases.items():
        loader = arlo_style.input_loader(name, obj_name='l', **kw)
        assert (loader.returns_dataset, loader.returns_env) == (returns_dataset, returns_env), name
        datasets, envs = loader.get_input(blocks=[block], n_inputs_to_load=3, train_data=data, env=env)
        if returns_dataset:
            assert len(datasets) == 3 and all(len(d.dataset) == size for d in datasets), name
        else:
            assert datasets is None
        if returns_env:
            assert len(envs) == 3
        else:
            assert envs is None


# -- metrics -------------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_discounted_reward_batch_and_non_batch_and_which_one_is_better():
    data, env = car_on_hill_data(200), car_on_hill()
    out = fqi(discounted_reward()).learn(train_data=data, env=env)
    non_batch = DiscountedReward(obj_name='dr', n_episodes=3, env_dict_of_params=None, batch=False, seeder=2,
                                 log_mode='console', checkpoint_log_path=None, verbosity=0, n_jobs=1,
                                 job_type='process')
    batch = DiscountedReward(obj_name='dr_batch', n_episodes=3, batch=True, verbosity=0)
    ag_eval = non_batch.evaluate(block_res=out, block=None, train_data=None, env=env)
    assert finite(ag_eval) and ag_eval == non_batch.eval_mean and finite(non_batch.eval_var)
    assert finite(batch.evaluate(block_res=out, env=env))
    assert (non_batch.requires_dataset, non_batch.requires_env) == (False, True)
    assert non_batch.which_one_is_better(block_1_eval=2.0, block_2_eval=1.0) == 0
    assert non_batch.which_one_is_better(block_1_eval=1.0, block_2_eval=2.0) == 1


def test_discounted_reward_env_dict_of_params_on_lqg():
    class Gain:
        def draw_action(self, state):
            return -0.5 * np.asarray(state)

    env = LQG(obj_name='lqg', env_noise=0.0 * np.eye(1), controller_noise=np.eye(1), verbosity=0)
    res = BlockOutput(obj_name='res', policy=BasePolicy(policy=Gain(), regressor_type='generic_regressor'))
    quiet = DiscountedReward(obj_name='quiet', n_episodes=5, verbosity=0).evaluate(block_res=res, env=env)
    noisy = DiscountedReward(obj_name='noisy', n_episodes=5, verbosity=0,
                             env_dict_of_params={'is_eval_phase': True}).evaluate(block_res=res, env=env)
    assert finite(quiet) and finite(noisy) and noisy != quiet  # the controller noise acts only in evaluation


def test_td_error():
    data = car_on_hill_data(200)
    out = fqi(discounted_reward()).learn(train_data=data)
    td = TDError(obj_name='td', seeder=2, log_mode='console', checkpoint_log_path=None, verbosity=0, n_jobs=1,
                 job_type='process')
    assert (td.requires_dataset, td.requires_env) == (True, False)
    value = td.evaluate(block_res=out, block=None, train_data=data, env=None)
    assert finite(value) and value >= 0 and td.eval_mean == value
    assert td.which_one_is_better(block_1_eval=1.0, block_2_eval=2.0) == 0  # smaller is better


def test_time_series_rolling_average_and_some_specific_metric():
    metric = discounted_reward()
    ts = TimeSeriesRollingAverageDiscountedReward(obj_name='ts', n_episodes_train=20, n_evaluations=2,
                                                  n_episodes_eval=2, n_episodes_per_fit=None,
                                                  data_gen_block=data_gen(metric, 100, obj_name='ts_gen'),
                                                  env_dict_of_params=None, batch=False, seeder=2, verbosity=0)
    block = fqi(metric)
    value = ts.evaluate(block_res=None, block=block, train_data=None, env=SeriesEnv(obj_name='series', max_time_step=200, period=4 * np.pi))
    assert finite(value) and finite(ts.eval_var)
    assert (ts.requires_dataset, ts.requires_env) == (False, True)
    some = SomeSpecificMetric(obj_name='placeholder', seeder=2, log_mode='console', checkpoint_log_path=None,
                              verbosity=3, n_jobs=1, job_type='process')
    assert some.obj_name == 'placeholder'


# -- Tuner -------------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_tuner_consistency_not_parametrised_and_heatmap(tmp_path):
    data, env = car_on_hill_data(200), car_on_hill()
    td = TDError(obj_name='td', verbosity=0)
    inconsistent = TunerOptuna(block_to_opt=fqi(td), eval_metric=td, input_loader=LoadSameEnv(obj_name='env_only'),
                               obj_name='inconsistent', seeder=2, log_mode='console', checkpoint_log_path=None,
                               verbosity=0, n_jobs=1, job_type='process', output_save_periodicity=25)
    assert inconsistent.is_metric_consistent_with_input_loader() is False
    assert inconsistent.is_tune_successful is False
    # a block with is_parametrised False is learnt once over the inputs: (agent, eval) come back
    metric = discounted_reward()
    fixed = fqi(metric, obj_name='fixed_fqi')
    fixed.is_parametrised = False  # 'one can also create a block with is_parametrised equal to False' (the reference, on blocks)
    once = TunerOptuna(block_to_opt=fixed, eval_metric=metric, obj_name='once', n_trials=1, verbosity=0,
                       input_loader=LoadUniformSubSampleWithReplacementAndEnv(obj_name='l', single_split_length=150),
                       n_holdout_seeds=0, create_heatmap=False, progress=False)
    agent, agent_eval = once.tune(train_data=data, env=env)
    assert agent is not None and finite(agent_eval)
    tuner = TunerOptuna(block_to_opt=fqi(metric), eval_metric=metric,
                        input_loader=LoadUniformSubSampleWithReplacementAndEnv(obj_name='l', single_split_length=150),
                        obj_name='fqi_heatmap', checkpoint_log_path=str(tmp_path / 'ckpt'), verbosity=0,
                        output_save_periodicity=1, sampler='RANDOM', n_trials=4, n_holdout_seeds=0, progress=False)
    best_agent, best_agent_eval = tuner.tune(train_data=data, env=env)
    assert best_agent is not None and finite(best_agent_eval) and tuner.is_tune_successful is True
    path = tuner.create_explanatory_heatmap_hyperparameters()
    assert path and os.path.getsize(path) > 0 and path.endswith('.html')
    assert glob.glob(str(tmp_path / 'ckpt' / 'fqi_heatmap' / '**' / '*.pkl'), recursive=True)  # saved agents
