"""The MuJoCo environments of the ARLO reference on gymnasium's v5 environments."""

import copy

import cloudpickle
import numpy as np
import pytest
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv

from arlo_dag import ArloTypeError, ArloValueError, Box
from arlo_dag.units import build_env
from stages import BaseAnt, BaseHalfCheetah, BaseHopper, BaseHumanoid, BaseMujoco, BaseSwimmer, BaseWalker2d

pytestmark = [pytest.mark.mujoco]

CLASSES = [BaseHalfCheetah, BaseAnt, BaseHopper, BaseHumanoid, BaseSwimmer, BaseWalker2d]
HORIZON = 20


def _run_episode(env, max_steps):
    """Steps until absorbing or the horizon; returns (observations, rewards, absorbing flags, infos)."""
    obs = [env.reset()]
    rewards, flags, infos = [], [], []
    for _ in range(max_steps):
        o, r, a, info = env.step(env.sample_from_box_action_space())
        obs.append(o)
        rewards.append(r)
        flags.append(a)
        infos.append(info)
        if a or info.get("horizon_reached"):
            break
    return np.array(obs), np.array(rewards), flags, infos


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_resets_steps_and_ends_at_horizon(cls):
    # no early termination, so the episode must end exactly at the horizon
    kwargs = {"terminate_when_unhealthy": False} if cls in (BaseAnt, BaseHopper, BaseHumanoid, BaseWalker2d) else {}
    env = cls(obj_name="m", horizon=HORIZON, verbosity=0, **kwargs)
    assert isinstance(env.observation_space, Box) and isinstance(env.action_space, Box)
    assert env.gamma == 0.99 and env.info.horizon == HORIZON
    assert env.info.dt == pytest.approx(env.mujoco_env.dt)
    obs, rewards, flags, infos = _run_episode(env, 3 * HORIZON)
    assert len(rewards) == HORIZON and env.n_steps == HORIZON
    assert infos[-1]["horizon_reached"] and not any(i.get("horizon_reached") for i in infos[:-1])
    assert not any(flags)  # a time limit is not an absorbing state
    assert obs.shape == (HORIZON + 1,) + env.observation_space.shape and np.all(np.isfinite(obs))
    assert np.all(np.isfinite(rewards)) and np.ptp(obs[:, 0]) > 0  # it really simulates
    env.reset()
    assert env.n_steps == 0


def test_reference_defaults_reach_gymnasium():
    hop = BaseHopper(obj_name="h", verbosity=0)
    assert (hop.gamma, hop.horizon) == (0.99, 1000)
    assert hop.mujoco_env._ctrl_cost_weight == 1e-3 and hop.mujoco_env._reset_noise_scale == 5e-3
    ant = BaseAnt(obj_name="a", verbosity=0)
    assert ant.mujoco_env._ctrl_cost_weight == 0.5 and ant.mujoco_env._healthy_z_range == (0.2, 1.0)
    cheetah = BaseHalfCheetah(obj_name="c", verbosity=0, ctrl_cost_weight=0.3, exclude_current_positions_from_observation=False)
    assert cheetah.mujoco_env._ctrl_cost_weight == 0.3 and cheetah.observation_space.shape == (18,)
    assert BaseHumanoid(obj_name="u", verbosity=0).mujoco_env._forward_reward_weight == 1.25
    assert BaseSwimmer(obj_name="s", verbosity=0).mujoco_env._ctrl_cost_weight == 1e-4
    assert BaseWalker2d(obj_name="w", verbosity=0).mujoco_env._healthy_z_range == (0.8, 2.0)


def test_hopper_terminates_as_absorbing():
    env = BaseHopper(obj_name="h", horizon=500, verbosity=0)
    env.seed(0)
    env.reset()
    for _ in range(500):
        _, _, absorbing, info = env.step(env.action_space.high)  # full torque: it falls quickly
        if absorbing:
            break
    assert absorbing and env.n_steps < 500 and not info.get("horizon_reached")


def test_seed_really_reseeds():
    env = BaseHopper(obj_name="h", horizon=HORIZON, verbosity=0)
    env.seed(5)
    a = _run_episode(env, HORIZON)
    env.seed(5)
    b = _run_episode(env, HORIZON)
    env.set_local_prng(6)
    c = _run_episode(env, HORIZON)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0][0], c[0][0])  # another initial state (gymnasium's generator) ...
    # ... and the same seed gives what raw gymnasium gives
    raw = HopperEnv()
    raw.reset(seed=5)
    env.seed(5)
    assert np.array_equal(env.reset(), raw.reset()[0])


def test_spec_copy_and_pickle_continue_identically(tmp_path):
    env = BaseWalker2d(obj_name="w", horizon=HORIZON, verbosity=0)
    env.set_params({"ctrl_cost_weight": 0.5, "horizon": 12})
    assert env.recipe_spec().params == {"ctrl_cost_weight": 0.5, "horizon": 12}
    spec = env.to_spec()
    a, b = spec.build(seed=3), build_env(spec, 3)
    assert a.mujoco_env._ctrl_cost_weight == 0.5 and a.horizon == 12
    ra, rb = _run_episode(a, 50), _run_episode(b, 50)
    assert np.array_equal(ra[0], rb[0]) and np.array_equal(ra[1], rb[1]) and len(ra[1]) <= 12
    # mid-episode copies carry the simulator state, the counter and the generators
    a.reset()
    for _ in range(5):
        a.step(a.sample_from_box_action_space())
    clones = [copy.deepcopy(a), cloudpickle.loads(cloudpickle.dumps(a)), build_env(a, None)]
    actions = [a.sample_from_box_action_space() for _ in range(5)]
    assert all(np.array_equal(c.sample_from_box_action_space(), actions[0]) for c in clones)  # same local_prng
    for clone in clones:
        assert clone.n_steps == 5 and clone.mujoco_env._ctrl_cost_weight == 0.5
    expected = [a.step(x) for x in actions]
    for clone in clones:
        got = [clone.step(x) for x in actions]
        assert all(np.array_equal(e[0], g[0]) and e[1] == g[1] for e, g in zip(expected, got))


def test_params_of_the_gymnasium_env():
    env = BaseSwimmer(obj_name="s", verbosity=0)
    assert env.get_params(["ctrl_cost_weight", "gamma"]) == {"ctrl_cost_weight": 1e-4, "gamma": 0.99}
    env.set_params({"forward_reward_weight": 2.0})
    assert env.mujoco_env._forward_reward_weight == 2.0
    with pytest.raises(ArloValueError, match="no member 'nope'"):
        env.set_params({"nope": 1})
    with pytest.raises(ArloValueError, match="no member 'nope'"):
        env.get_params(["nope"])
    x = env.sample_from_box_action_space()
    assert x.shape == (2,) and np.all(np.abs(x) <= 1)
    assert env.sample_from_box_observation_space().shape == (8,)


def test_generic_base_mujoco_by_name():
    env = BaseMujoco(obj_name="ip", env_name="InvertedPendulum-v5", horizon=10, verbosity=0)
    assert env.observation_space.shape == (4,) and env.to_spec().build(1).horizon == 10


def test_bad_input():
    with pytest.raises(ArloValueError, match="unknown MuJoCo environment 'Hoper'"):
        BaseMujoco(obj_name="x", env_name="Hoper")
    with pytest.raises(ArloValueError, match="unknown MuJoCo environment"):
        BaseMujoco(obj_name="x", env_name="Hopper-v3")
    with pytest.raises(ArloValueError, match="env_name"):
        BaseMujoco(obj_name="x")
    with pytest.raises(ArloValueError, match="XML file 'no_such_model.xml' does not exist"):
        BaseHopper(obj_name="x", xml_file="no_such_model.xml")
    with pytest.raises(ArloValueError, match="does not exist"):
        BaseAnt(obj_name="x", xml_file="/tmp/definitely/not/here.xml")
    with pytest.raises(ArloValueError, match="horizon"):
        BaseSwimmer(obj_name="x", horizon=0)
    with pytest.raises(ArloValueError, match="gamma"):
        BaseSwimmer(obj_name="x", gamma=1.5)
    with pytest.raises(ArloTypeError, match="rejected its arguments"):
        BaseMujoco(obj_name="x", env_name="Swimmer", env_kwargs={"no_such_argument": 1})


def test_random_data_from_a_mujoco_env(tmp_path):
    from arlo_dag import DiscountedReward, Integer
    from stages import DataGenerationRandomUniformPolicy

    gen = DataGenerationRandomUniformPolicy(
        eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="gen", algo_params={
            "n_samples": Integer(hp_name="n_samples", current_actual_value=60, obj_name="ns")})
    env = BaseHalfCheetah(obj_name="c", horizon=HORIZON, verbosity=0)
    data = gen.learn(env=env, store=str(tmp_path)).train_data
    last = data.get_episode_terminals()
    assert len(data) == 60 and np.flatnonzero(last).tolist() == [19, 39, 59]
    assert data.get_states().shape == (60, 17) and data.get_actions().shape == (60, 6)
    again = DataGenerationRandomUniformPolicy(
        eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="gen", algo_params={
            "n_samples": Integer(hp_name="n_samples", current_actual_value=60, obj_name="ns")})
    assert np.array_equal(again.learn(env=BaseHalfCheetah(obj_name="c", horizon=HORIZON, verbosity=0),
                                      store=False).train_data.get_states(), data.get_states())


@pytest.mark.slow
@pytest.mark.dask
def test_wrapped_mujoco_spec_runs_on_a_dask_worker(tmp_path):
    """The data generation stage runs in a Dask worker process, which rebuilds the env from its spec."""
    from arlo_dag import BaseObservationWrapper, DaskExecutor, DiscountedReward, Integer
    from stages import DataGenerationRandomUniformPolicy
    from stages.features.engineering import SelectedStateFeaturesWrapper

    spec = BaseHopper(obj_name="h", horizon=HORIZON, verbosity=0).to_spec().wrapped(
        SelectedStateFeaturesWrapper, selected_state_features=[0, 3, 5])
    assert issubclass(spec.factory, BaseObservationWrapper)

    def gen():
        return DataGenerationRandomUniformPolicy(
            eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="gen", algo_params={
                "n_samples": Integer(hp_name="n_samples", current_actual_value=50, obj_name="ns")})

    serial = gen().learn(env=spec, store=False).train_data
    with DaskExecutor(n_workers=1) as executor:
        remote = gen().learn(env=spec, store=str(tmp_path), executor=executor).train_data
    assert remote.get_states().shape == (50, 3)
    assert np.array_equal(remote.get_states(), serial.get_states())
    assert np.array_equal(remote.get_rewards(), serial.get_rewards())
