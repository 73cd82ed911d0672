"""Environment identity: ``learn()`` takes a snapshot
of the environment's state, that snapshot is what the run uses, and its fingerprint is the hash of
that state; no environment shares mutable defaults; ``BlockOutput.env`` reads like an environment."""

import array
import copy
import os
import subprocess
import sys
import textwrap

import cloudpickle
import numpy as np
import pytest

from arlo_dag import BaseEnvironment, Box, DiscountedReward, EnvSpec, Integer, OfflineRLPipeline
from arlo_dag.identity import Unhashable
from arlo_dag.units import as_env_spec
from stages import (
    LQG,
    BaseCarOnHill,
    BaseHopper,
    DataGenerationRandomUniformPolicy,
    DataPreparationIdentity,
    FeatureEngineeringIdentity,
)
from tests.conftest import make_small_offline_pipeline

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _lqg(**kw):
    return LQG(obj_name="lqg", A=np.eye(2), B=np.eye(2), Q=np.eye(2), R=np.eye(2), env_noise=np.eye(2),
               controller_noise=np.eye(2), horizon=10, verbosity=0, **kw)


def _data_pipeline(n_samples=60):
    """LQG-sized: random data -> identity preparation -> identity features (three cached stages)."""
    metric = DiscountedReward(obj_name="dr", n_episodes=2, batch=True)
    gen = DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name="gen", algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples, obj_name="ns")})
    blocks = [gen, DataPreparationIdentity(eval_metric=metric, obj_name="prep"),
              FeatureEngineeringIdentity(eval_metric=metric, obj_name="fe")]
    return OfflineRLPipeline(list_of_block_objects=blocks, eval_metric=metric, obj_name="lqg_data")


def _statuses(pipeline):
    return [r.status for r in pipeline.last_run.records]


def _same_data(a, b):
    return (a.gamma == b.gamma and np.array_equal(a.get_states(), b.get_states())
            and np.array_equal(a.get_rewards(), b.get_rewards())
            and np.array_equal(a.get_next_states(), b.get_next_states()))


@pytest.mark.slow
@pytest.mark.parametrize("change", ["gamma", "env_noise"])
def test_in_place_change_misses_every_stage_and_the_run_uses_it(change, tmp_path):
    store = str(tmp_path / "store")
    env = _lqg()
    pipe = _data_pipeline()
    before = pipe.learn(env=env, store=store, progress=False).train_data
    assert set(_statuses(pipe)) == {"miss"}
    pipe.learn(env=env, store=store, progress=False)
    assert set(_statuses(pipe)) == {"hit"}  # unchanged: every stage hits

    if change == "gamma":
        env.gamma = 0.5
    else:
        env.env_noise[:] *= 0.01
    after = pipe.learn(env=env, store=store, progress=False).train_data
    assert _statuses(pipe) == ["miss"] * 3
    uncached = _data_pipeline().learn(env=env, store=False, progress=False).train_data
    assert _same_data(after, uncached)
    if change == "gamma":
        assert after.gamma == 0.5 and before.gamma == 0.9
    else:
        # the run really used the smaller noise: it equals a run on an LQG built with it
        quiet = LQG(obj_name="lqg", A=np.eye(2), B=np.eye(2), Q=np.eye(2), R=np.eye(2), env_noise=0.01 * np.eye(2),
                    controller_noise=np.eye(2), horizon=10, verbosity=0)
        built = _data_pipeline().learn(env=quiet, store=False, progress=False).train_data
        assert _same_data(after, built) and not np.array_equal(after.get_rewards(), before.get_rewards())
    # and the changed environment, learnt again, hits
    pipe.learn(env=env, store=store, progress=False)
    assert set(_statuses(pipe)) == {"hit"}


@pytest.mark.slow
def test_in_place_gamma_change_misses_the_model_and_the_evaluation(tmp_path):
    store = str(tmp_path / "store")
    env = BaseCarOnHill(obj_name="car", verbosity=0)
    pipe = make_small_offline_pipeline(n_samples=200)
    first = pipe.learn(env=env, store=store, progress=False)
    env.gamma = 0.5
    second = pipe.learn(env=env, store=store, progress=False)
    assert len(pipe.last_run.records) >= 5 and set(_statuses(pipe)) == {"miss"}  # evaluation included
    uncached = make_small_offline_pipeline(n_samples=200).learn(env=env, store=False, progress=False)
    assert second.train_data.gamma == 0.5 == uncached.train_data.gamma and first.train_data.gamma == 0.95
    assert second.policy_eval["eval_mean"] == uncached.policy_eval["eval_mean"]
    assert second.policy_eval["eval_mean"] != first.policy_eval["eval_mean"]  # discounted by 0.5 now


def test_the_snapshot_is_isolated_from_later_changes():
    env = _lqg()
    spec = as_env_spec(env)
    fingerprint = spec.fingerprint()
    env.gamma, env.A[0, 0] = 0.3, 7.0
    built = spec.build(seed=1)
    assert built.gamma == 0.9 and built.A[0, 0] == 1.0 and spec.fingerprint() == fingerprint
    built.gamma = 0.1  # nor does a built environment change its spec
    assert spec.build().gamma == 0.9 and spec.gamma == 0.9
    changed = as_env_spec(env)
    assert changed.fingerprint() != fingerprint and changed.build().A[0, 0] == 7.0


def test_neutral_and_real_differences_in_the_fingerprint():
    base = as_env_spec(_lqg()).fingerprint()
    assert as_env_spec(LQG(obj_name="renamed", A=np.eye(2), B=np.eye(2), Q=np.eye(2), R=np.eye(2),
                           env_noise=np.eye(2), controller_noise=np.eye(2), horizon=10, verbosity=2,
                           log_mode="console")).fingerprint() == base  # name and logging are not identity
    env = _lqg()
    env.verbosity = 1
    assert as_env_spec(env).fingerprint() == base
    env.horizon = 11
    assert as_env_spec(env).fingerprint() != base
    stepped = _lqg()
    stepped.reset()  # moves its generator: another state (over-invalidation is the safe side)
    assert as_env_spec(stepped).fingerprint() != base


def test_no_shared_mutable_defaults():
    a = LQG(obj_name="a")
    a.env_noise *= 0.01
    a.A[:] = 3.0
    a.controller_noise[0, 0] = 5.0
    fresh = LQG(obj_name="b")
    assert fresh.env_noise[0, 0] == 1.0 and fresh.A[0, 0] == 1.0 and fresh.controller_noise[0, 0] == 1.0
    defaults = [d for d in LQG.__init__.__defaults__ if isinstance(d, np.ndarray)]
    assert defaults and all(np.array_equal(d, np.eye(1)) for d in defaults)
    mine = np.eye(1)
    c = LQG(obj_name="c", Q=mine)
    mine[0, 0] = 9.0  # the caller's array is copied too
    assert c.Q[0, 0] == 1.0


@pytest.mark.slow
@pytest.mark.mujoco
def test_same_fingerprints_in_fresh_processes_under_different_hash_seeds():
    code = textwrap.dedent("""
        import numpy as np
        from arlo_dag.units import as_env_spec
        from stages import LQG, BaseCarOnHill, BaseHopper
        from stages.features.engineering import SelectedStateFeaturesWrapper
        lqg = LQG(obj_name="lqg", A=np.eye(2), B=np.eye(2), Q=np.eye(2), R=np.eye(2), env_noise=np.eye(2),
                  controller_noise=np.eye(2), horizon=10, verbosity=0)
        lqg.env_noise[:] *= 0.01
        lqg.gamma = 0.5
        car = BaseCarOnHill(obj_name="car", verbosity=0)
        hop = BaseHopper(obj_name="h", horizon=20, verbosity=0)
        hop.gamma = 0.9
        specs = [as_env_spec(lqg), as_env_spec(car), as_env_spec(hop),
                 as_env_spec(car).wrapped(SelectedStateFeaturesWrapper, selected_state_features=[1]),
                 as_env_spec(lqg).with_params(horizon=4)]
        print(" ".join(s.fingerprint() for s in specs))
    """)
    outs = []
    for seed in ("0", "4242"):
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180, cwd=REPO,
                             env={"PYTHONPATH": REPO, "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1",
                                  "PYTHONHASHSEED": seed})
        assert res.returncode == 0, res.stderr
        outs.append(res.stdout.split())
    assert outs[0] == outs[1] and len(outs[0]) == 5 and len(set(outs[0])) == 5
    here = {}
    exec(code.replace('print(" ".join', 'result = (" ".join'), here)  # noqa: S102 - the same code in this process
    assert here["result"].split() == outs[0]


@pytest.mark.mujoco
def test_mujoco_snapshot():
    env = BaseHopper(obj_name="h", horizon=20, verbosity=0)
    spec = as_env_spec(env)
    assert spec.fingerprint() == as_env_spec(BaseHopper(obj_name="other", horizon=20, verbosity=0)).fingerprint()
    assert spec.observation_space.shape == (11,) and spec.gamma == 0.99 and spec.horizon == 20
    again = cloudpickle.loads(cloudpickle.dumps(spec))
    assert again.fingerprint() == spec.fingerprint()
    a, b = spec.build(seed=3), again.build(seed=3)
    x = np.full(3, 0.2)
    assert np.array_equal(a.reset(), b.reset()) and np.array_equal(a.step(x)[0], b.step(x)[0])

    env.gamma = 0.5
    gamma_spec = as_env_spec(env)
    assert gamma_spec.fingerprint() != spec.fingerprint() and gamma_spec.build(1).gamma == 0.5
    assert spec.build(1).gamma == 0.99  # the earlier snapshot kept its own
    # members of gymnasium's environment and the compiled model are carried and identified too
    env.mujoco_env._ctrl_cost_weight = 0.25
    weight_spec = as_env_spec(env)
    assert weight_spec.fingerprint() != gamma_spec.fingerprint()
    assert cloudpickle.loads(cloudpickle.dumps(weight_spec)).build(1).mujoco_env._ctrl_cost_weight == 0.25
    env.mujoco_env.model.opt.timestep = 0.004
    model_spec = as_env_spec(env)
    assert model_spec.fingerprint() != weight_spec.fingerprint()
    assert cloudpickle.loads(cloudpickle.dumps(model_spec)).build(2).mujoco_env.model.opt.timestep == 0.004
    assert weight_spec.build(2).mujoco_env.model.opt.timestep == 0.002
    assert copy.deepcopy(model_spec).fingerprint() == model_spec.fingerprint()


def test_block_output_env_reads_like_an_environment(tmp_path):
    out = _data_pipeline(n_samples=20).learn(env=_lqg(), store=str(tmp_path), progress=False)
    spec = out.env
    assert isinstance(spec, EnvSpec) and isinstance(spec.observation_space, Box)
    assert spec.observation_space.shape == (2,) and spec.action_space.shape == (2,)
    assert (spec.gamma, spec.horizon) == (0.9, 10) and spec.info.gamma == 0.9
    assert spec.get_params(["gamma"]) == {"gamma": 0.9}
    with pytest.raises(AttributeError, match=r"build\(seed\)"):
        spec.step(np.zeros(2))
    with pytest.raises(AttributeError):
        spec.gamma = 0.1  # read-only
    env = spec.build(seed=0)  # what to step
    assert env.reset().shape == (2,)
    car = as_env_spec(BaseCarOnHill(obj_name="car", verbosity=0)).with_params(gamma=0.7)
    assert car.gamma == 0.7 and car.observation_space.shape == (2,)


class _WithArray(BaseEnvironment):
    def __init__(self, obj_name="w"):
        super().__init__(obj_name=obj_name, verbosity=0)
        self.observation_space, self.action_space = Box(np.zeros(1), np.ones(1)), Box(np.zeros(1), np.ones(1))
        self.gamma, self.horizon = 0.9, 5
        self.blob = array.array("d", [1.0])

    def step(self, action):
        return np.zeros(1), 0.0, False, {}

    def reset(self, state=None):
        return np.zeros(1)


def test_an_unhashable_state_raises_unhashable_naming_the_member():
    spec = as_env_spec(_WithArray())
    with pytest.raises(Unhashable, match=r"'w'.*member 'blob'"):
        spec.fingerprint()
    with pytest.raises(Unhashable):  # remembered, raised again
        spec.fingerprint()
    assert spec == spec and spec != as_env_spec(_WithArray())  # no guessed equality
    assert spec.build(seed=1).blob[0] == 1.0  # it still builds: the stages just run uncached


def test_recipes_still_work():
    spec = EnvSpec(LQG, {"obj_name": "lqg", "horizon": 7}, {"gamma": 0.5})
    assert not spec.is_snapshot and spec.build(1).horizon == 7 and spec.gamma == 0.5
    assert spec == EnvSpec(LQG, {"obj_name": "renamed", "horizon": 7}, {"gamma": 0.5})
    assert spec != EnvSpec(LQG, {"obj_name": "lqg", "horizon": 7}, {"gamma": 0.6})
    assert cloudpickle.loads(cloudpickle.dumps(spec)).fingerprint() == spec.fingerprint()


def test_an_unhashable_environment_runs_uncached_and_says_why(tmp_path):
    pipe = _data_pipeline(n_samples=20)
    out = pipe.learn(env=_WithArray(), store=str(tmp_path), progress=False)
    assert len(out.train_data) == 20
    assert all(r.key is None and "blob" in r.reason for r in pipe.last_run.records)
