"""The MushroomRL-backed environments and the LQG, BaseEnvironment's contract, and a
user's own environment, defined in their own file, through an offline pipeline."""

import copy
import importlib
import subprocess
import sys
import textwrap

import cloudpickle
import numpy as np
import pytest

from arlo_dag import (
    ArloTypeError,
    ArloValueError,
    BaseEnvironment,
    Box,
    DiscountedReward,
    Discrete,
    EnvSpec,
    Integer,
    OfflineRLPipeline,
)
from arlo_dag.units import as_env_spec, build_env
from stages import (
    LQG,
    BaseCarOnHill,
    BaseCartPole,
    BaseGridWorld,
    BaseInvertedPendulum,
    DataGenerationRandomUniformPolicy,
    ModelGenerationMushroomOfflineFQI,
)
from tests.conftest import small_fqi_params

MAKERS = {
    "grid": lambda **kw: BaseGridWorld(height=3, width=4, goal=(2, 3), obj_name="grid", verbosity=0, **kw),
    "car": lambda **kw: BaseCarOnHill(obj_name="car", verbosity=0, **kw),
    "cartpole": lambda **kw: BaseCartPole(obj_name="cartpole", verbosity=0, **kw),
    "pendulum": lambda **kw: BaseInvertedPendulum(obj_name="pendulum", verbosity=0, **kw),
    "lqg": lambda **kw: LQG(obj_name="lqg", verbosity=0, **kw),
}


def _action(env, rng):
    if isinstance(env.action_space, Discrete):
        return np.array([rng.integers(env.action_space.n)])
    return rng.uniform(env.action_space.low, env.action_space.high)


def _rollout(env, n, seed=0):
    rng = np.random.default_rng(seed)
    out = [np.asarray(env.reset(), dtype=float).copy()]
    for _ in range(n):
        obs, reward, absorbing, info = env.step(_action(env, rng))
        out.append(np.append(np.asarray(obs, dtype=float).ravel(), [reward, float(absorbing)]))
        if absorbing:
            out.append(np.asarray(env.reset(), dtype=float).copy())
    return out


def _same(a, b):
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def test_reference_defaults():
    cp, ip, car, grid = MAKERS["cartpole"](), MAKERS["pendulum"](), MAKERS["car"](), MAKERS["grid"]()
    assert (cp.gamma, cp.horizon, cp._m, cp._M, cp._l, cp._max_u, cp._noise_u) == (0.95, 3000, 2, 8, 0.5, 50, 10)
    assert (ip.gamma, ip.horizon, ip._max_u, ip.info.dt) == (0.99, 5000, 5, 0.01)
    assert (car.gamma, car.horizon) == (0.95, 100)
    assert (grid.gamma, grid.horizon, grid.observation_space.n, grid.action_space.n) == (0.9, 100, 12, 4)
    assert isinstance(ip.action_space, Box) and isinstance(cp.action_space, Discrete)


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_spec_rebuilds_identically_and_seed_matters(name):
    env = MAKERS[name]()
    spec = env.to_spec()
    recipe = env.recipe_spec()
    assert recipe.fingerprint() == EnvSpec(type(env), recipe.kwargs).fingerprint()
    assert spec.is_snapshot and spec == MAKERS[name]().to_spec()  # equal fresh instances: one fingerprint
    a, b, c = spec.build(seed=7), spec.build(seed=7), spec.build(seed=8)
    ra, rb, rc = _rollout(a, 40), _rollout(b, 40), _rollout(c, 40)
    assert _same(ra, rb)
    if name in ("cartpole", "lqg"):  # their randomness comes from local_prng only
        assert not _same(ra, rc)
    # a deep copy (what build_env does with an instance) and a cloudpickle round trip continue identically
    a2 = spec.build(seed=3)
    a2.reset()
    clone, pickled = copy.deepcopy(a2), cloudpickle.loads(cloudpickle.dumps(a2))
    original = _rollout(a2, 15, seed=1)
    assert _same(original, _rollout(clone, 15, seed=1)) and _same(original, _rollout(pickled, 15, seed=1))


def test_cartpole_does_not_touch_numpy_global_generator():
    env = MAKERS["cartpole"]()
    np.random.seed(0)
    before = np.random.get_state()[1].copy()
    _rollout(env, 30)
    assert np.array_equal(np.random.get_state()[1], before)


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_params_and_sampling(name):
    env = MAKERS[name]()
    env.set_params({"gamma": 0.5, "horizon": 7})
    assert env.get_params(["gamma", "horizon"]) == {"gamma": 0.5, "horizon": 7}
    assert env.info.gamma == 0.5 and env.info.horizon == 7
    rebuilt = env.to_spec().build()
    assert (rebuilt.gamma, rebuilt.horizon) == (0.5, 7)
    with pytest.raises(ArloValueError, match="no member"):
        env.set_params({"not_a_member": 1})
    with pytest.raises(ArloValueError, match="no member"):
        env.get_params(["not_a_member"])
    for space, sample in ((env.action_space, env.sample_from_box_action_space),
                          (env.observation_space, env.sample_from_box_observation_space)):
        if isinstance(space, Box):
            x = sample()
            assert x.shape == space.shape and np.all(x >= space.low) and np.all(x <= space.high)
        else:
            with pytest.raises(ArloTypeError, match="Box"):
                sample()


def test_box_sampling_fast_path_draws_like_the_general_path():
    env = LQG(obj_name="lqg", A=np.eye(2), B=np.eye(2), Q=np.eye(2), R=np.eye(2), env_noise=np.eye(2),
              controller_noise=np.eye(2), max_action=3.0)
    env.set_local_prng(4)
    fast = [env.sample_from_box_action_space() for _ in range(3)]
    rng = np.random.default_rng(4)
    assert all(np.array_equal(f, rng.uniform(-3 * np.ones(2), 3 * np.ones(2))) for f in fast)
    env.observation_space = Box(np.array([0.0, -np.inf, -1.0]), np.array([np.inf, 1.0, 1.0]))  # a new space
    x = env.sample_from_box_observation_space()
    assert x.shape == (3,) and x[0] >= 0 and x[1] <= 1 and -1 <= x[2] <= 1


def test_inverted_pendulum_uses_its_own_dt():
    env = MAKERS["pendulum"]()
    env.reset()
    obs, _, _, _ = env.step(np.array([0.0]))
    # from rest at pi/2 with no torque, one 0.01 s step barely moves it; a 0.1 s step would move it ~40x more
    assert abs(obs[0] - np.pi / 2) < 1e-3 and 0 < abs(obs[1]) < 0.2


def test_gridworld_reaches_goal_and_bad_input():
    env = BaseGridWorld(height=2, width=2, goal=(1, 1), obj_name="g", verbosity=0)
    assert env.reset()[0] == 0
    env.step(np.array([1]))  # down
    obs, reward, absorbing, _ = env.step(np.array([3]))  # right
    assert obs[0] == 3 and reward == 10 and absorbing
    with pytest.raises(ArloValueError, match="outside"):
        BaseGridWorld(height=2, width=2, goal=(2, 0), obj_name="g")
    with pytest.raises(ArloValueError, match="same cell"):
        BaseGridWorld(height=2, width=2, goal=(0, 0), obj_name="g")
    with pytest.raises(ArloValueError, match="height"):
        BaseGridWorld(height=0, width=2, goal=(0, 1), obj_name="g")


@pytest.mark.parametrize("cls", [BaseCarOnHill, BaseCartPole, BaseInvertedPendulum, LQG])
@pytest.mark.parametrize("kwargs, match", [({"horizon": 0}, "'horizon' must be an int >= 1"),
                                           ({"horizon": "10"}, "'horizon' must be an int >= 1"),
                                           ({"gamma": 0.0}, r"'gamma' must be a number in \(0, 1\]"),
                                           ({"gamma": 1.5}, "'gamma'"), ({"gamma": "x"}, "'gamma'")])
def test_bad_gamma_or_horizon_is_refused_with_the_env_name(cls, kwargs, match):
    with pytest.raises(ArloValueError, match=f"{cls.__name__} 'e'.*{match}"):
        cls(obj_name="e", verbosity=0, **kwargs)


def test_recorded_kwargs_include_defaults_and_copies():
    A = np.eye(1) * 0.9
    env = LQG(obj_name="lqg", A=A, horizon=5)
    A[0, 0] = 5.0  # mutating the caller's array later does not change the recipe
    recipe = env.recipe_spec()
    assert recipe.kwargs["A"][0, 0] == 0.9 and recipe.kwargs["max_pos"] == 1.0
    assert recipe == LQG(obj_name="other name", A=np.eye(1) * 0.9, horizon=5, max_pos=1.0).recipe_spec()
    assert recipe != LQG(obj_name="lqg", A=np.eye(1) * 0.9, horizon=6).recipe_spec()
    spec = env.to_spec()  # the snapshot: the same for the same state, names left out
    assert spec == LQG(obj_name="other name", A=np.eye(1) * 0.9, horizon=5, max_pos=1.0).to_spec()
    assert spec != LQG(obj_name="lqg", A=np.eye(1) * 0.9, horizon=6).to_spec()
    assert as_env_spec(env) == spec and build_env(spec, 1).horizon == 5 and spec.build().A[0, 0] == 0.9
    with pytest.raises(ArloTypeError):
        as_env_spec(object())


@pytest.mark.slow
@pytest.mark.mujoco
def test_spec_rebuilds_in_a_fresh_process(tmp_path):
    from stages import BaseHopper

    spec = BaseCartPole(obj_name="cp", horizon=50).to_spec().with_params(gamma=0.8)
    (tmp_path / "spec.pkl").write_bytes(cloudpickle.dumps(spec))
    hopper = BaseHopper(obj_name="h", horizon=20).to_spec()
    (tmp_path / "hopper.pkl").write_bytes(cloudpickle.dumps(hopper))
    hop = hopper.build(seed=5)
    hopper_expected = [hop.reset()] + [hop.step(np.full(3, 0.2))[0] for _ in range(5)]
    expected = _rollout(spec.build(seed=11), 10)
    code = textwrap.dedent(f"""
        import cloudpickle, numpy as np, sys
        sys.path.insert(0, {str(tmp_path)!r})
        spec = cloudpickle.loads(open({str(tmp_path / 'spec.pkl')!r}, 'rb').read())
        env = spec.build(seed=11)
        rng = np.random.default_rng(0)
        out = [np.asarray(env.reset(), dtype=float)]
        for _ in range(10):
            obs, r, ab, _ = env.step(np.array([rng.integers(env.action_space.n)]))
            out.append(np.append(np.asarray(obs, dtype=float).ravel(), [r, float(ab)]))
            if ab:
                out.append(np.asarray(env.reset(), dtype=float))
        np.save({str(tmp_path / 'out.npy')!r}, np.array(out, dtype=object), allow_pickle=True)
        hopper = cloudpickle.loads(open({str(tmp_path / 'hopper.pkl')!r}, 'rb').read())
        hop = hopper.build(seed=5)
        np.save({str(tmp_path / 'hopper.npy')!r}, np.array([hop.reset()] + [hop.step(np.full(3, 0.2))[0]
                                                                            for _ in range(5)]))
        print(spec.fingerprint(), env.gamma, hopper.fingerprint())
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=str(tmp_path),
                         env={"PYTHONPATH": str(importlib.import_module("stages").__path__[0].rsplit("/", 1)[0]),
                              "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"})
    assert res.returncode == 0, res.stderr
    fingerprint, gamma, hopper_fingerprint = res.stdout.split()
    assert fingerprint == spec.fingerprint() and float(gamma) == 0.8
    assert _same(list(np.load(tmp_path / "out.npy", allow_pickle=True)), expected)
    assert hopper_fingerprint == hopper.fingerprint()
    assert np.array_equal(np.load(tmp_path / "hopper.npy"), np.array(hopper_expected))


USER_ENV = '''
import numpy as np
from arlo_dag import BaseEnvironment, Box, Discrete


class WalkToTheRight(BaseEnvironment):
    """A 1-d walk on [0, 1]: action 1 moves right, 0 left; reward 1 and absorbing past 0.9."""

    def __init__(self, obj_name, step_size=0.1, seeder=2, horizon=15, gamma=0.9, verbosity=0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.step_size = step_size
        self.observation_space = Box(low=np.zeros(1), high=np.ones(1))
        self.action_space = Discrete(2)
        self.gamma, self.horizon = gamma, horizon
        self._x = np.zeros(1)

    def reset(self, state=None):
        self._x = np.array([self.local_prng.uniform(0.0, 0.5)]) if state is None else np.asarray(state, float)
        return self._x.copy()

    def step(self, action):
        move = self.step_size if int(np.asarray(action).ravel()[0]) == 1 else -self.step_size
        self._x = np.clip(self._x + move + self.local_prng.normal(0, 0.01), 0.0, 1.0)
        done = bool(self._x[0] > 0.9)
        return self._x.copy(), float(done), done, {}
'''


def test_user_environment_in_its_own_file_runs_through_a_pipeline(tmp_path, monkeypatch):
    (tmp_path / "my_user_env.py").write_text(USER_ENV)
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("my_user_env")
    env = module.WalkToTheRight(obj_name="walk", step_size=0.2)
    assert env.recipe_spec().kwargs["step_size"] == 0.2

    def make_pipeline():
        metric = DiscountedReward(obj_name="dr", n_episodes=4, batch=True)
        gen = DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name="gen", algo_params={
            "n_samples": Integer(hp_name="n_samples", current_actual_value=200, obj_name="ns")})
        fqi = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi",
                                                algo_params=small_fqi_params(n_estimators=5, n_iterations=5))
        return OfflineRLPipeline(list_of_block_objects=[gen, fqi], eval_metric=metric, obj_name="user_pipe")

    first = make_pipeline()
    out = first.learn(env=env, store=str(tmp_path / "store"), progress=False)
    assert out.train_data is not None and len(out.train_data) == 200
    assert np.isfinite(out.policy_eval["eval_mean"])
    assert {r.status for r in first.last_run.records} == {"miss"}
    # the learnt greedy policy walks right: it beats always going left (return 0)
    assert out.policy_eval["eval_mean"] > 0.3

    second = make_pipeline()
    again = second.learn(env=module.WalkToTheRight(obj_name="walk", step_size=0.2), store=str(tmp_path / "store"),
                         progress=False)
    assert [r.status for r in second.last_run.records] == ["hit"] * len(second.last_run.records)
    assert again.policy_eval["eval_mean"] == out.policy_eval["eval_mean"]


def test_user_environment_without_keywords_has_a_snapshot_but_no_recipe():
    class Positional(BaseEnvironment):
        def __init__(self, *args):
            super().__init__(obj_name="positional")

        def step(self, action):
            return np.zeros(1), 0.0, False, {}

        def reset(self, state=None):
            return np.zeros(1)

    with pytest.raises(ArloTypeError, match=r"\*args"):
        Positional(1).recipe_spec()
    spec = Positional(1).to_spec()  # a snapshot needs no constructor record
    assert isinstance(spec.build(seed=1), Positional) and spec == Positional(2).to_spec()
