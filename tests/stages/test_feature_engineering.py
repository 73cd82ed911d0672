"""Feature engineering blocks: RFS, FSCMI and Nystroem on datasets and environments."""

import numpy as np
import pytest

from arlo_dag import BaseEnvironment, Box, CapabilityError, Discrete, Integer, OfflineRLPipeline, SomeSpecificMetric
from arlo_dag.core.errors import ArloTypeError
from arlo_dag.units import build_env
from stages import (
    DataGenerationRandomUniformPolicy,
    DataPreparationIdentity,
    FeatureEngineeringFSCMI,
    FeatureEngineeringIdentity,
    FeatureEngineeringNystroemMap,
    FeatureEngineeringRFS,
)
from stages.features.engineering import NystroemObservationWrapper, SelectedStateFeaturesWrapper
from stages.features.selection import mixed_mutual_information

RELEVANT = [0, 1, 2, 3, 4]
N_NOISE = 5


class RelevantAndNoiseEnv(BaseEnvironment):
    """5 relevant state variables (a chain s4 -> s3 -> s2 -> s0 -> reward, s1 -> reward) and
    ``n_noise`` variables redrawn at random each step, which the reward and dynamics ignore."""

    def __init__(self, obj_name="relevant_and_noise", n_noise=N_NOISE, horizon=10, gamma=0.9, seeder=2,
                 verbosity=0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.n_noise = n_noise
        d = 5 + n_noise
        self.observation_space = Box(low=-np.ones(d), high=np.ones(d))
        self.action_space = Box(low=-np.ones(1), high=np.ones(1))
        self.horizon, self.gamma = horizon, gamma
        self._s = np.zeros(d)

    def reset(self, state=None):
        self._s = self.local_prng.uniform(-1, 1, size=5 + self.n_noise) if state is None else np.asarray(state)
        return self._s.copy()

    def step(self, action):
        s, a = self._s, float(np.clip(np.ravel(action)[0], -1, 1))
        rng = self.local_prng
        reward = s[0] - s[1] ** 2 + 0.2 * a
        new = rng.uniform(-1, 1, size=len(s))
        new[0] = 0.5 * s[0] + 0.5 * s[2]
        new[1] = 0.9 * s[1] + 0.1 * a
        new[2] = 0.5 * s[2] + 0.5 * s[3]
        new[3] = 0.5 * s[3] + 0.5 * s[4]
        new[4] = 0.9 * s[4] + 0.1 * rng.uniform(-1, 1)
        new[:5] = np.clip(new[:5] + 0.05 * rng.normal(size=5), -1, 1)
        self._s = new
        return new.copy(), float(reward), False, {}


class TinyDiscreteObsEnv(BaseEnvironment):
    def __init__(self, obj_name="tiny_discrete", seeder=2, verbosity=0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.observation_space, self.action_space = Discrete(4), Discrete(2)
        self.horizon, self.gamma = 10, 0.9
        self._s = 0

    def reset(self, state=None):
        self._s = 0
        return np.array([0])

    def step(self, action):
        self._s = (self._s + int(np.ravel(action)[0])) % 4
        return np.array([self._s]), float(self._s == 3), False, {}


class OneDimEnv(BaseEnvironment):
    def __init__(self, obj_name="one_dim", seeder=2, verbosity=0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.observation_space, self.action_space = Box(-np.ones(1), np.ones(1)), Box(-np.ones(1), np.ones(1))
        self.horizon, self.gamma = 10, 0.9
        self._s = np.zeros(1)

    def reset(self, state=None):
        self._s = self.local_prng.uniform(-1, 1, size=1)
        return self._s.copy()

    def step(self, action):
        self._s = np.clip(self._s + 0.1 * np.ravel(action), -1, 1)
        return self._s.copy(), float(-self._s[0] ** 2), False, {}


METRIC = SomeSpecificMetric(obj_name="none")


def gen_block(n_samples, name="gen", seeder=3):
    return DataGenerationRandomUniformPolicy(
        eval_metric=METRIC, obj_name=name, seeder=seeder,
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples, obj_name="ns")})


def dataset(n_samples, seeder=3, env=None):
    return gen_block(n_samples, seeder=seeder).learn(env=env or RelevantAndNoiseEnv(), store=False).train_data


@pytest.fixture(scope="module")
def data_1500():
    return dataset(1500)


def small_rfs(name="rfs", **kw):
    from xgboost import XGBRegressor

    from arlo_dag import Categorical

    block = FeatureEngineeringRFS(eval_metric=METRIC, obj_name=name, **kw)
    params = block.get_params()
    params["feature_selector"] = Categorical(
        hp_name="feature_selector", obj_name="fs",
        current_actual_value=XGBRegressor(n_estimators=40, max_depth=3, n_jobs=1, random_state=0))
    block.set_params(params)
    return block


def _with_value(block, key, value):
    """``block`` with its hyper-parameter ``key`` set to ``value``."""
    params = block.get_params()
    params[key] = params[key].with_value(value)
    block.set_params(params)
    return block


def fscmi(name="fscmi", threshold=0.05, **kw):
    return _with_value(FeatureEngineeringFSCMI(eval_metric=METRIC, obj_name=name, **kw), "threshold", threshold)


def nystroem(name="ny", n_components=20, **kw):
    return _with_value(FeatureEngineeringNystroemMap(eval_metric=METRIC, obj_name=name, **kw), "n_components",
                       n_components)


def statuses(unit):
    return [r.status for r in unit.last_run.records]


# -- evidence: the right features are selected --------------------------------------------------------------------
def test_rfs_keeps_relevant_and_drops_noise(data_1500):
    out = small_rfs().learn(train_data=data_1500, store=False)
    kept = out.extras["selected_state_features"]
    assert set(RELEVANT) <= set(kept)
    assert len(set(kept) - set(RELEVANT)) <= 1
    assert out.train_data.get_states().shape == (1500, len(kept))
    assert np.array_equal(out.train_data.get_states(), data_1500.get_states()[:, kept])
    assert np.array_equal(out.train_data.get_next_states(), data_1500.get_next_states()[:, kept])
    assert out.train_data.observation_space.shape == (len(kept),)
    assert out.extras["selected_action_features"] == [0]


@pytest.mark.slow
def test_fscmi_keeps_relevant_and_drops_noise(data_1500):
    out = fscmi().learn(train_data=data_1500, store=False)
    kept = out.extras["selected_state_features"]
    assert set(RELEVANT) <= set(kept)
    assert len(set(kept) - set(RELEVANT)) <= 1
    assert out.train_data.get_states().shape[1] == len(kept)
    assert out.extras["selection_order"][0] in RELEVANT
    assert all(s >= 0.05 for s in out.extras["cmi_scores"])


def test_mixed_mi_estimator_sees_dependence_and_independence():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(800, 1))
    dependent = mixed_mutual_information(x, x + 0.3 * rng.normal(size=(800, 1)), k=5)
    independent = mixed_mutual_information(x, rng.normal(size=(800, 1)), k=5)
    exact = 0.5 * np.log(1 + 1 / 0.09)  # Gaussian channel
    assert abs(dependent - exact) < 0.15
    assert abs(independent) < 0.05
    discrete = rng.integers(0, 3, size=(800, 1)).astype(float)
    mixed = mixed_mutual_information(discrete, discrete + 0.01 * rng.normal(size=(800, 1)), k=5)
    assert abs(mixed - np.log(3)) < 0.15


# -- environments: fitted once, applied at each step ------------------------------------------------------------
def test_rfs_on_env_returns_wrapped_spec_that_rebuilds():
    block = small_rfs(data_gen_block_for_env_wrap=gen_block(1500, name="wrap_gen"))
    out = block.learn(env=RelevantAndNoiseEnv(), store=False)
    assert out.train_data is None
    spec = out.env
    assert spec.factory is SelectedStateFeaturesWrapper
    kept = spec.kwargs["selected_state_features"]
    assert set(RELEVANT) <= set(kept)
    a, b = build_env(spec, seed=5), build_env(spec, seed=5)
    raw = build_env(spec.inner, seed=5)
    obs_a, obs_b, obs_raw = a.reset(), b.reset(), raw.reset()
    assert np.array_equal(obs_a, obs_b) and np.array_equal(obs_a, obs_raw[kept])
    assert a.observation_space.shape == (len(kept),)
    step_a, step_raw = a.step(np.array([0.3]))[0], raw.step(np.array([0.3]))[0]
    assert np.array_equal(step_a, step_raw[kept])


def test_nystroem_on_dataset_and_env():
    data = dataset(300)
    block = nystroem(data_gen_block_for_env_wrap=gen_block(200, name="wrap_gen"))
    out = block.learn(train_data=data, env=RelevantAndNoiseEnv(), store=False)
    ny = out.extras["nystroem"]
    assert out.train_data.get_states().shape == (300, 20)
    assert np.allclose(out.train_data.get_states(), ny.transform(data.get_states()))
    assert np.allclose(out.train_data.get_next_states(), ny.transform(data.get_next_states()))
    space = out.train_data.observation_space
    assert np.all(out.train_data.get_states() <= space.high + 1e-9)
    env = build_env(out.env, seed=1)
    raw = build_env(out.env.inner, seed=1)
    assert isinstance(env, NystroemObservationWrapper)
    assert np.allclose(env.reset(), ny.transform(raw.reset().reshape(1, -1))[0])
    # applied, not refitted: the map in the rebuilt env is the fitted one
    assert np.array_equal(env.nystroem.components_, ny.components_)


def test_env_only_fits_on_data_gen_block(store):
    block = nystroem(data_gen_block_for_env_wrap=gen_block(150, name="wrap_gen"))
    out = block.learn(env=RelevantAndNoiseEnv(), store=store)
    assert out.train_data is None
    assert out.extras["nystroem"].components_.shape == (20, 10)


def test_one_dimensional_observations_pass_through():
    data = dataset(200, env=OneDimEnv())
    for block in (small_rfs(), fscmi()):
        out = block.learn(train_data=data, env=OneDimEnv(), store=False)
        assert out.train_data is data
        assert out.env == OneDimEnv().to_spec()


# -- bad input, before work --------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [small_rfs, fscmi, nystroem])
def test_discrete_observations_refused(make):
    with pytest.raises(CapabilityError, match="Discrete observation"):
        make().learn(env=TinyDiscreteObsEnv(), store=False)


@pytest.mark.parametrize("cls", [FeatureEngineeringRFS, FeatureEngineeringFSCMI, FeatureEngineeringNystroemMap])
def test_data_gen_block_must_be_a_data_generation_block(cls):
    with pytest.raises(ArloTypeError, match="data_gen_block_for_env_wrap"):
        cls(eval_metric=METRIC, obj_name="x", data_gen_block_for_env_wrap=DataPreparationIdentity(METRIC, "p"))


def test_default_data_gen_block_is_random_uniform_100000():
    block = FeatureEngineeringFSCMI(eval_metric=METRIC, obj_name="f")
    gen = block.data_gen_block_for_env_wrap
    assert isinstance(gen, DataGenerationRandomUniformPolicy)
    assert gen.get_params()["n_samples"].current_actual_value == 100000


# -- store round trip and swaps ----------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("make", [small_rfs, fscmi, nystroem])
def test_output_round_trips_through_store(make, store):
    data = dataset(400)
    first = make().learn(train_data=data, store=store)
    block = make()
    second = block.learn(train_data=data, store=store)
    assert statuses(block) == ["hit"]
    assert second.train_data == first.train_data
    assert second.extras.keys() == first.extras.keys()


@pytest.mark.slow
def test_swap_of_feature_block_reuses_upstream(store):
    from stages import ModelGenerationMushroomOfflineFQI  # noqa: F401  (pipelines end where they like)

    def pipeline(fe):
        blocks = [gen_block(400), DataPreparationIdentity(METRIC, "prep"), fe]
        return OfflineRLPipeline(list_of_block_objects=blocks, eval_metric=METRIC, obj_name="pipe")

    env = RelevantAndNoiseEnv()
    first = pipeline(FeatureEngineeringIdentity(METRIC, "fe"))
    first.learn(env=env, store=store, progress=False)
    assert statuses(first) == ["miss", "miss", "miss"]
    for fe in (small_rfs("fe"), fscmi("fe"), nystroem("fe")):
        swapped = pipeline(fe)
        out = swapped.learn(env=env, store=store, progress=False)
        assert statuses(swapped) == ["hit", "hit", "miss"]
        assert out.train_data.get_states().shape[1] != 10


def test_online_pipeline_wraps_env_once_and_caches(store):
    from arlo_dag import OnlineRLPipeline

    def pipe():
        block = nystroem("fe", data_gen_block_for_env_wrap=gen_block(150, name="wrap_gen"))
        return OnlineRLPipeline(list_of_block_objects=[block], eval_metric=METRIC, obj_name="online")

    first = pipe()
    out = first.learn(env=RelevantAndNoiseEnv(), store=store, progress=False)
    assert out.env.factory is NystroemObservationWrapper
    again = pipe()
    out2 = again.learn(env=RelevantAndNoiseEnv(), store=store, progress=False)
    assert statuses(again) == ["hit", "hit"]  # the data-generation node and the feature node
    assert out2.env == out.env
    assert np.allclose(build_env(out2.env, seed=3).reset(), build_env(out.env, seed=3).reset())


def test_rfs_on_discrete_actions_keeps_actions():
    from stages import BaseCarOnHill

    env = BaseCarOnHill(obj_name="car", verbosity=0)
    data = gen_block(600).learn(env=env, store=False).train_data
    out = small_rfs().learn(train_data=data, store=False)
    assert np.array_equal(out.train_data.get_actions(), data.get_actions())
    assert out.train_data.discrete_actions
    assert set(out.extras["selected_state_features"]) <= {0, 1}
