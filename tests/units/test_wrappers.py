"""Wrappers as EnvSpec recipes: a wrapped environment rebuilds identically from its
spec, fitted state included, in this process and in a fresh one."""

import copy
import importlib
import os
import subprocess
import sys
import textwrap

import cloudpickle
import numpy as np
import pytest

from arlo_dag import ArloTypeError, BaseEnvironment, BaseObservationWrapper, DiscountedReward, EnvSpec, Integer
from arlo_dag.units import build_env
from stages import LQG, BaseCarOnHill, BaseHopper, DataGenerationRandomUniformPolicy

USER_WRAPPERS = '''
import numpy as np
from arlo_dag import BaseActionWrapper, BaseObservationWrapper, BaseRewardWrapper, Box


class SelectObservations(BaseObservationWrapper):
    """Keep the observation dimensions at ``indices`` (what a feature selection returns)."""

    def __init__(self, env, indices, obj_name=None, seeder=2):
        super().__init__(env=env, obj_name=obj_name, seeder=seeder)
        self.indices = np.asarray(indices, dtype=int)
        low, high = env.observation_space.low, env.observation_space.high
        self.observation_space = Box(low[self.indices], high[self.indices])

    def observation(self, observation):
        return np.asarray(observation)[self.indices]


class TransformObservations(BaseObservationWrapper):
    """Apply a fitted scikit-learn transformer to every observation."""

    def __init__(self, env, transformer, obj_name=None):
        super().__init__(env=env, obj_name=obj_name)
        self.transformer = transformer
        dim = transformer.transform(np.zeros((1, env.observation_space.shape[0]))).shape[1]
        self.observation_space = Box(-np.inf * np.ones(dim), np.inf * np.ones(dim))

    def observation(self, observation):
        return self.transformer.transform(np.asarray(observation, dtype=float).reshape(1, -1))[0]


class UnitActions(BaseActionWrapper):
    """Actions in [-1, 1] mapped onto the wrapped environment's Box."""

    def __init__(self, env, obj_name=None):
        super().__init__(env=env, obj_name=obj_name)
        self._low, self._high = env.action_space.low, env.action_space.high
        self.action_space = Box(-np.ones(env.action_space.shape), np.ones(env.action_space.shape))

    def action(self, action):
        return self._low + (np.clip(action, -1, 1) + 1) * 0.5 * (self._high - self._low)


class ScaleReward(BaseRewardWrapper):
    def __init__(self, env, scale, obj_name=None):
        super().__init__(env=env, obj_name=obj_name)
        self.scale = float(scale)

    def reward(self, reward):
        return self.scale * reward
'''


@pytest.fixture(scope="module")
def wrappers(tmp_path_factory):
    folder = tmp_path_factory.mktemp("user_wrappers")
    (folder / "my_wrappers.py").write_text(USER_WRAPPERS)
    sys.path.insert(0, str(folder))
    try:
        module = importlib.import_module("my_wrappers")
        module.folder = folder
        yield module
    finally:
        sys.path.remove(str(folder))
        sys.modules.pop("my_wrappers", None)


def _lqg_spec():
    return LQG(obj_name="lqg", A=np.eye(3), B=np.eye(3), Q=np.eye(3), R=np.eye(3), env_noise=0.01 * np.eye(3),
               controller_noise=np.eye(3), horizon=15, verbosity=0).to_spec()


def _fitted_scaler(seed=0):
    from sklearn.preprocessing import StandardScaler

    return StandardScaler().fit(np.random.default_rng(seed).normal(1.0, 2.0, size=(50, 3)))


def _rollout(env, n=15, seed=0):
    rng = np.random.default_rng(seed)
    out = [np.append(np.asarray(env.reset(), dtype=float), 0.0)]
    for _ in range(n):
        obs, reward, absorbing, _ = env.step(rng.uniform(-1, 1, size=env.action_space.shape))
        out.append(np.append(np.asarray(obs, dtype=float), reward))
    return np.array(out)


def _chain(wrappers, scaler=None):
    spec = _lqg_spec().wrapped(wrappers.ScaleReward, scale=0.5).wrapped(wrappers.UnitActions)
    return spec.wrapped(wrappers.TransformObservations, transformer=scaler or _fitted_scaler()).wrapped(
        wrappers.SelectObservations, indices=np.array([2, 0]))


def test_wrapped_env_applies_every_wrapper(wrappers):
    env = _chain(wrappers).build(seed=4)
    base = _lqg_spec().build(seed=4)
    assert env.observation_space.shape == (2,) and np.all(env.action_space.high == 1)
    obs = env.reset()
    raw = base.reset()
    scaler = _fitted_scaler()
    assert np.allclose(obs, scaler.transform(raw.reshape(1, -1))[0][[2, 0]])
    obs, reward, _, _ = env.step(np.zeros(3))
    raw_obs, raw_reward, _, _ = base.step(np.zeros(3))  # the unit action 0 is the centre of [-1, 1]
    assert np.allclose(obs, scaler.transform(raw_obs.reshape(1, -1))[0][[2, 0]]) and reward == 0.5 * raw_reward
    assert env.unwrapped() is env.env.env.env.env and isinstance(env.unwrapped(), LQG)
    assert env.obj_name.endswith("SelectObservations")


def test_rebuilds_identically_fitted_state_included(wrappers):
    spec = _chain(wrappers)
    a, b = spec.build(seed=9), spec.build(seed=9)
    assert np.array_equal(_rollout(a), _rollout(b))
    assert not np.array_equal(_rollout(spec.build(seed=9)), _rollout(spec.build(seed=10)))
    # the built environment's recipe rebuilds the same chain; its snapshot rebuilds it as it is now
    assert np.array_equal(_rollout(a.recipe_spec().build(seed=9)), _rollout(spec.build(seed=9)))
    assert a.recipe_spec().inner.inner.inner.inner.factory is LQG
    assert spec.build().to_spec() == spec.build().to_spec() != a.to_spec()  # a's generator was reseeded
    assert np.array_equal(_rollout(a.to_spec().build(seed=9)), _rollout(spec.build(seed=9)))
    # copies and pickles of the spec, and of the built environment, behave the same
    again = cloudpickle.loads(cloudpickle.dumps(spec))
    assert again.fingerprint() == spec.fingerprint()
    assert np.array_equal(_rollout(again.build(seed=9)), _rollout(spec.build(seed=9)))
    env = spec.build(seed=2)
    env.reset()
    env.step(np.zeros(3))
    clone, pickled = copy.deepcopy(env), cloudpickle.loads(cloudpickle.dumps(env))
    actions = [np.full(3, 0.3), np.full(3, -0.2)]
    expected = [env.step(x) for x in actions]
    for other in (clone, pickled):
        got = [other.step(x) for x in actions]
        assert all(np.array_equal(e[0], g[0]) and e[1] == g[1] for e, g in zip(expected, got))


@pytest.mark.slow
def test_fitted_state_is_part_of_the_fingerprint(wrappers):
    spec = _chain(wrappers)
    assert spec.fingerprint() == _chain(wrappers).fingerprint()
    assert spec.fingerprint() != _chain(wrappers, scaler=_fitted_scaler(seed=1)).fingerprint()
    base = _lqg_spec()
    assert base.wrapped(wrappers.SelectObservations, indices=np.array([0, 1])).fingerprint() != \
        base.wrapped(wrappers.SelectObservations, indices=np.array([0, 2])).fingerprint()
    assert base.wrapped(wrappers.ScaleReward, scale=0.5).fingerprint() == \
        base.wrapped(wrappers.ScaleReward, scale=0.5, obj_name="renamed").fingerprint()  # names are not identity
    assert spec.inner.factory is wrappers.TransformObservations and spec.inner.inner.factory is wrappers.UnitActions


@pytest.mark.slow
def test_spec_and_fingerprint_in_a_fresh_process(wrappers, tmp_path):
    spec = _chain(wrappers)
    (tmp_path / "spec.pkl").write_bytes(cloudpickle.dumps(spec))
    expected = _rollout(spec.build(seed=9))
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(wrappers.folder)!r})
        import cloudpickle, numpy as np
        spec = cloudpickle.loads(open({str(tmp_path / 'spec.pkl')!r}, 'rb').read())
        env = spec.build(seed=9)
        rng = np.random.default_rng(0)
        out = [np.append(np.asarray(env.reset(), dtype=float), 0.0)]
        for _ in range(15):
            obs, reward, absorbing, _ = env.step(rng.uniform(-1, 1, size=env.action_space.shape))
            out.append(np.append(np.asarray(obs, dtype=float), reward))
        np.save({str(tmp_path / 'out.npy')!r}, np.array(out))
        # the same recipe written again from scratch in this process hashes the same
        import my_wrappers
        from sklearn.preprocessing import StandardScaler
        from stages import LQG
        lqg = LQG(obj_name="lqg", A=np.eye(3), B=np.eye(3), Q=np.eye(3), R=np.eye(3), env_noise=0.01 * np.eye(3),
                  controller_noise=np.eye(3), horizon=15, verbosity=0).to_spec()
        scaler = StandardScaler().fit(np.random.default_rng(0).normal(1.0, 2.0, size=(50, 3)))
        fresh = lqg.wrapped(my_wrappers.ScaleReward, scale=0.5).wrapped(my_wrappers.UnitActions).wrapped(
            my_wrappers.TransformObservations, transformer=scaler).wrapped(
            my_wrappers.SelectObservations, indices=np.array([2, 0]))
        print(spec.fingerprint(), fresh.fingerprint())
    """)
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=str(tmp_path),
                         env={"PYTHONPATH": repo, "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"})
    assert res.returncode == 0, res.stderr
    loaded, fresh = res.stdout.split()
    assert loaded == spec.fingerprint() and fresh == spec.fingerprint()
    assert np.array_equal(np.load(tmp_path / "out.npy"), expected)


@pytest.mark.mujoco
def test_wrapped_mujoco_env_copies_and_rebuilds(wrappers):
    spec = BaseHopper(obj_name="h", horizon=20, verbosity=0).to_spec().wrapped(
        wrappers.SelectObservations, indices=np.arange(5)).wrapped(wrappers.ScaleReward, scale=2.0)
    env = spec.build(seed=1)
    assert env.observation_space.shape == (5,) and env.horizon == 20
    env.reset()
    env.step(np.zeros(3))
    clone = build_env(env)  # build_env deep-copies an instance
    x = np.full(3, 0.1)
    a, b = env.step(x), clone.step(x)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1] and clone.unwrapped().n_steps == 2
    assert np.array_equal(_rollout(spec.build(seed=1), 10), _rollout(spec.build(seed=1), 10))


def test_wrapped_spec_feeds_a_data_generation_block(wrappers, tmp_path):
    spec = BaseCarOnHill(obj_name="car", verbosity=0).to_spec().wrapped(
        wrappers.SelectObservations, indices=np.array([1]))

    def gen():
        return DataGenerationRandomUniformPolicy(
            eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="gen", algo_params={
                "n_samples": Integer(hp_name="n_samples", current_actual_value=50, obj_name="ns")})

    first = gen()
    data = first.learn(env=spec, store=str(tmp_path)).train_data
    assert data.get_states().shape == (50, 1) and data.observation_space.shape == (1,)
    second = gen()
    again = second.learn(env=spec, store=str(tmp_path)).train_data  # the same recipe: a cache hit
    assert [r.status for r in second.last_run.records] == ["hit"]
    assert np.array_equal(again.get_states(), data.get_states())
    # an instance built from it is a snapshot: another identity (a miss) with the same data, since
    # stages reseed; a second unseeded build has the same state, so it hits
    for status in ("miss", "hit"):
        block = gen()
        built = block.learn(env=spec.build(), store=str(tmp_path)).train_data
        assert [r.status for r in block.last_run.records] == [status]
        assert np.array_equal(built.get_states(), data.get_states())


def test_bad_input(wrappers):
    with pytest.raises(ArloTypeError, match="'env' must be a BaseEnvironment"):
        wrappers.ScaleReward(env="not an env", scale=1.0)
    with pytest.raises(ArloTypeError, match="callable"):
        EnvSpec(42)
    with pytest.raises(TypeError):
        BaseObservationWrapper(env=_lqg_spec().build())  # abstract: observation() is not implemented
    assert isinstance(_lqg_spec().build(), BaseEnvironment)
