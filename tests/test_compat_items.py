"""Issue 9, items 1-7: an ARLO script's habits that must work (tiny budgets)."""

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor

import stages
from arlo_dag import (
    BaseEnvironment,
    Box,
    Categorical,
    DataSetError,
    DiscountedReward,
    Discrete,
    Integer,
    OfflineRLPipeline,
    Real,
    TabularDataSet,
)
from arlo_dag.core.errors import ArloError


def metric(n=3):
    return DiscountedReward(obj_name="dr", n_episodes=n, batch=True, verbosity=0)


def car_data(n=200, seed=0):
    env = stages.BaseCarOnHill(obj_name="car", verbosity=0)
    gen = stages.DataGenerationRandomUniformPolicy(metric(), "gen", verbosity=0, algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=n, obj_name="ns")})
    return gen.learn(env=env, store=False).train_data, env


def small_trees(n_iterations=2):
    return {"approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor, obj_name="a"),
            "n_iterations": Integer(hp_name="n_iterations", current_actual_value=n_iterations, obj_name="it"),
            "n_estimators": Integer(hp_name="n_estimators", current_actual_value=5, obj_name="ne")}


# -- 1: Real / Integer holding None (§22.1) ------------------------------------------------------------------

def test_real_and_integer_accept_none_and_mutate_from_the_whole_range():
    assert Real(hp_name="target_entropy", current_actual_value=None, obj_name="te").current_actual_value is None
    n = Integer(hp_name="n_steps", current_actual_value=None, obj_name="ns", range_of_values=[3, 4], to_mutate=True)
    assert n.current_actual_value is None
    n.mutate(first_mutation=False)  # no perturbation window around None: the whole range
    assert n.current_actual_value in (3, 4)
    assert Integer(hp_name="k", current_actual_value=2, obj_name="k").with_value(None).current_actual_value is None
    with pytest.raises(ArloError, match="'k'.*number"):
        Integer(hp_name="k", current_actual_value="two", obj_name="k")


@pytest.mark.parametrize("cls", [stages.ModelGenerationMushroomOnlineSAC, stages.ModelGenerationMushroomOnlineDDPG])
def test_sac_and_ddpg_learn_with_reference_style_none_defaults(cls):
    def hp(kind, name, value):
        return kind(hp_name=name, current_actual_value=value, obj_name=f"{name}_x")

    params = {"n_epochs": hp(Integer, "n_epochs", 1), "n_steps": hp(Integer, "n_steps", None),
              "n_steps_per_fit": hp(Integer, "n_steps_per_fit", None), "n_episodes": hp(Integer, "n_episodes", 2),
              "n_episodes_per_fit": hp(Integer, "n_episodes_per_fit", 1),
              "initial_replay_size": hp(Integer, "initial_replay_size", 20), "batch_size": hp(Integer, "batch_size", 8)}
    if cls is stages.ModelGenerationMushroomOnlineSAC:
        params["target_entropy"] = hp(Real, "target_entropy", None)
    block = cls(eval_metric=metric(2), obj_name="ac", algo_params=params, verbosity=0)
    assert block.algo_params["n_steps"].current_actual_value is None
    out = block.learn(env=stages.LQG("lqg", horizon=10, verbosity=0), store=False)
    assert out.policy is not None and np.isfinite(out.policy_eval["eval_mean"])
    assert block.algo_params["n_episodes"].current_actual_value == 2


# -- 2: partial algo_params merge into the defaults; FQI builds its eps-greedy policy (§15.1) ---------------

@pytest.mark.parametrize("cls", [stages.ModelGenerationMushroomOfflineFQI, stages.ModelGenerationMushroomOfflineDoubleFQI])
def test_fqi_without_policy_builds_eps_greedy_and_learns(cls):
    from mushroom_rl.policy import EpsGreedy

    block = cls(eval_metric=metric(), obj_name="fqi", algo_params=small_trees(), verbosity=0)
    assert isinstance(block.algo_params["policy"].current_actual_value, EpsGreedy)
    assert block.algo_params["n_iterations"].current_actual_value == 2  # the given value is kept
    # another regressor than XGBoost: XGBoost's own defaults are not merged (they would reach ExtraTrees)
    assert "colsample_bytree" not in block.algo_params and "subsample" not in block.algo_params
    data, env = car_data()
    out = block.learn(train_data=data, env=env, store=False)
    assert out.policy is not None and np.isfinite(out.policy_eval["eval_mean"])


def test_partial_algo_params_keep_the_other_defaults_offline():
    fqi = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", verbosity=0, algo_params={
        "n_iterations": Integer(hp_name="n_iterations", current_actual_value=4, obj_name="it")})
    assert fqi.algo_params["n_iterations"].current_actual_value == 4
    assert fqi.algo_params["n_estimators"].current_actual_value == 300  # XGBoost's defaults kept
    assert set(fqi.default_algo_params()) <= set(fqi.algo_params)
    lspi = stages.ModelGenerationMushroomOfflineLSPI(metric(), "lspi", verbosity=0, algo_params={
        "n_basis_per_dim": Integer(hp_name="n_basis_per_dim", current_actual_value=2, obj_name="nb")})
    assert set(lspi.algo_params) == set(lspi.default_algo_params())
    assert lspi.algo_params["n_basis_per_dim"].current_actual_value == 2
    # set_params (what a tuner calls) merges the same way
    fqi.set_params({"n_iterations": Integer(hp_name="n_iterations", current_actual_value=7, obj_name="it")})
    assert fqi.algo_params["n_iterations"].current_actual_value == 7 and "policy" in fqi.algo_params


# -- 3: an observation that does not fit the observation space is never broadcast --------------------------

class ScalarObsEnv(BaseEnvironment):
    """Declares a 2-d observation space; reset/step return ``obs_shape`` arrays."""

    def __init__(self, obj_name="scalar_obs", obs_shape=(1,), seeder=2, verbosity=0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.obs_shape = obs_shape
        self.observation_space = Box(low=-np.ones(2), high=np.ones(2))
        self.action_space = Discrete(2)
        self.gamma, self.horizon = 0.9, 5
        self._t = 0

    def _obs(self):
        return np.arange(1, 1 + int(np.prod(self.obs_shape)), dtype=float).reshape(self.obs_shape) + self._t

    def reset(self, state=None):
        self._t = 0
        return self._obs()

    def step(self, action):
        self._t += 1
        return self._obs(), 0.0, False, {}


def _generate(env):
    gen = stages.DataGenerationRandomUniformPolicy(metric(), "gen", verbosity=0, algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=6, obj_name="ns")})
    return gen.learn(env=env, store=False).train_data


def test_data_generation_refuses_observations_that_do_not_fit_the_space():
    with pytest.raises(DataSetError, match=r"'scalar_obs'.*shape \(1,\).*observation_space has shape \(2,\)"):
        _generate(ScalarObsEnv())


def test_data_generation_stores_what_the_env_returns_when_it_fits():
    data = _generate(ScalarObsEnv(obj_name="column_obs", obs_shape=(2, 1)))  # 2 values, as a column
    states = data.get_states()
    assert states.shape == (6, 2)
    np.testing.assert_array_equal(states[0], [1.0, 2.0])  # not [1, 1]: nothing broadcast
    np.testing.assert_array_equal(states[1], [2.0, 3.0])


# -- 4: FSCMI's ordered_features ----------------------------------------------------------------------------

def test_fscmi_ordered_features_after_learn():
    rng = np.random.default_rng(0)
    n = 300
    states = rng.uniform(-1, 1, size=(n, 3))
    actions = rng.integers(0, 2, size=(n, 1))
    next_states = states.copy()
    next_states[:, 0] = np.clip(states[:, 0] + 0.1 * (2 * actions[:, 0] - 1), -1, 1)
    next_states[:, 1:] = rng.uniform(-1, 1, size=(n, 2))  # noise
    rewards = next_states[:, 0]
    data = TabularDataSet.from_arrays(states, actions, rewards, next_states, np.zeros(n), np.zeros(n),
                                      observation_space=Box(low=-np.ones(3), high=np.ones(3)),
                                      action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                                      gamma=0.9, horizon=10, obj_name="d")
    fe = stages.FeatureEngineeringFSCMI(metric(), "fscmi", verbosity=0, algo_params={
        "threshold": Real(hp_name="threshold", current_actual_value=0.05, obj_name="t"),
        "k": Integer(hp_name="k", current_actual_value=5, obj_name="k")})
    assert fe.ordered_features is None
    out = fe.learn(train_data=data, store=False)
    assert fe.ordered_features == list(out.extras["selection_order"])
    assert fe.ordered_features and fe.ordered_features[0] == 0  # the variable that drives reward and dynamics


# -- 5: TabularDataSet.dataset and observation_space are plain members --------------------------------------

def _one_dim_dataset():
    samples = [(np.array([0.1]), np.array([1]), 0.0, np.array([0.2]), False, False) for _ in range(4)]
    return TabularDataSet(dataset=samples, observation_space=Box(low=-np.ones(1), high=np.ones(1)),
                          action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                          gamma=0.9, horizon=10, obj_name="ds")


def test_dataset_and_observation_space_may_be_assigned_in_either_order():
    ds = _one_dim_dataset()
    two_d = [(np.array([0.1, 0.3]), np.array([1]), 0.0, np.array([0.2, 0.4]), False, False) for _ in range(5)]
    ds.dataset = two_d  # the space is still 1-d: not refused yet
    ds.observation_space = Box(low=-np.ones(2), high=np.ones(2))
    assert ds.get_states().shape == (5, 2)


def test_an_inconsistent_dataset_is_refused_when_used():
    ds = _one_dim_dataset()
    ds.observation_space = Box(low=-np.ones(3), high=np.ones(3))
    with pytest.raises(DataSetError, match=r"'ds'.*shape \(1,\).*shape \(3,\)"):
        ds.get_states()
    fqi = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=small_trees(), verbosity=0)
    with pytest.raises(DataSetError, match="'fqi'.*'train_data'"):
        fqi.learn(train_data=ds, store=False)


# -- 6: full_block_instantiation(info_MDP) (§14.5, §15.2) ---------------------------------------------------

@pytest.mark.parametrize("cls", [stages.ModelGenerationMushroomOfflineFQI, stages.ModelGenerationMushroomOnlineSAC])
def test_full_block_instantiation(cls):
    block = cls(eval_metric=metric(), obj_name="mg", verbosity=0)
    assert block.fully_instantiated is False and block.info_MDP is None
    info = stages.BaseCarOnHill(obj_name="car", verbosity=0).info
    assert block.full_block_instantiation(info) is True
    assert block.fully_instantiated is True and block.info_MDP is info
    assert set(block.default_algo_params()) <= set(block.algo_params)
    with pytest.raises(ArloError, match="'mg'.*'info_MDP'"):
        block.full_block_instantiation("not an MDPInfo")


def test_full_block_instantiation_refuses_data_of_another_mdp():
    fqi = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=small_trees(), verbosity=0)
    fqi.full_block_instantiation(stages.BaseGridWorld(height=3, width=3, goal=(2, 2), obj_name="gw", verbosity=0).info)
    data, _ = car_data(50)
    with pytest.raises(ArloError, match="'fqi'.*observation_space"):
        fqi.learn(train_data=data, store=False)


# -- 7: an offline block's own learn(train_data=...) fits and returns the policy (§15.1) --------------------

def test_offline_block_learn_on_data_alone_returns_the_policy():
    data, env = car_data()
    fqi = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=small_trees(), verbosity=0)
    out = fqi.learn(train_data=data, store=False)
    assert out.policy is not None and out.policy_eval is None  # nothing to evaluate on: no error either
    actions = out.policy.draw_action(data.get_states()[0])
    assert int(np.ravel(actions)[0]) in (0, 1)
    # with an env the metric evaluates as before
    assert fqi.learn(train_data=data, env=env, store=False).policy_eval is not None
    # inside a pipeline too: the last block is evaluated by the pipeline on its env
    pipe = OfflineRLPipeline([fqi], eval_metric=metric(), obj_name="p", verbosity=0)
    assert pipe.learn(train_data=data, env=env, store=False, progress=False).policy_eval is not None


def test_fscmi_ordered_features_after_a_pipeline_learn():
    rng = np.random.default_rng(1)
    n = 300
    states = rng.uniform(-1, 1, size=(n, 3))
    actions = rng.integers(0, 2, size=(n, 1))
    next_states = rng.uniform(-1, 1, size=(n, 3))
    next_states[:, 0] = np.clip(states[:, 0] + 0.1 * (2 * actions[:, 0] - 1), -1, 1)
    data = TabularDataSet.from_arrays(states, actions, next_states[:, 0], next_states, np.zeros(n), np.zeros(n),
                                      observation_space=Box(low=-np.ones(3), high=np.ones(3)),
                                      action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                                      gamma=0.9, horizon=10, obj_name="d")
    fe = stages.FeatureEngineeringFSCMI(metric(), "fscmi", verbosity=0)
    pipe = OfflineRLPipeline(list_of_block_objects=[fe], eval_metric=metric(), obj_name="fe_pipe", verbosity=0)
    out = pipe.learn(train_data=data, store=False, progress=False)
    assert pipe.list_of_block_objects[0].ordered_features == list(out.extras["selection_order"])
    assert pipe.list_of_block_objects[0].ordered_features[0] == 0
