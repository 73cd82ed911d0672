"""The online blocks' contract: bad input refused before learning, NaN -> StageError, policies that
pickle into the cache and load in a fresh process, learning curves and their plot, save()."""

import os
import subprocess
import sys
import textwrap
import time

import cloudpickle
import numpy as np
import pytest
import torch

import stages
from arlo_dag import (
    ArloValueError,
    BaseEnvironment,
    Box,
    CapabilityError,
    DiscountedReward,
    Discrete,
    OnlineRLPipeline,
    StageError,
    load,
)
from arlo_dag.engine.metric import SomeSpecificMetric

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class NaNRewardChain(BaseEnvironment):
    """A 1-d chain with Discrete(2) actions whose reward is NaN."""

    def __init__(self, obj_name="nan_chain", horizon=20, gamma=0.9, seeder=2, verbosity=0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.observation_space = Box(low=-np.ones(1), high=np.ones(1))
        self.action_space = Discrete(2)
        self.horizon, self.gamma = horizon, gamma
        self._x = np.zeros(1)

    def reset(self, state=None):
        self._x = self.local_prng.uniform(-1, 1, size=1)
        return self._x.copy()

    def step(self, action):
        self._x = np.clip(self._x + (0.1 if int(np.ravel(action)[0]) else -0.1), -1, 1)
        return self._x.copy(), float("nan"), False, {}


class NaNLQG(stages.LQG):
    """An LQG whose reward is NaN (a Box-action environment for the policy-gradient blocks)."""

    def step(self, action):
        state, _, absorbing, info = super().step(action)
        return state, float("nan"), absorbing, info


def metric(n=5):
    return DiscountedReward("dr", n_episodes=n, batch=True, verbosity=0)


def lqg():
    return stages.LQG("lqg", horizon=10, verbosity=0)


def cartpole():
    return stages.BaseCartPole("cartpole", horizon=50, verbosity=0)


def tiny(block, replay=True, **extra):
    kw = dict(n_episodes=None, n_episodes_per_fit=None, n_steps=100, n_steps_per_fit=1 if replay else 50, n_epochs=1)
    if replay:
        kw.update(initial_replay_size=50, batch_size=16)
    kw.update(extra)
    return block.set_param_values(**kw)


# -- bad input, refused before learning -------------------------------------------------------------------

def test_dqn_refuses_box_actions_before_learning():
    block = tiny(stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn", verbosity=0))
    start = time.perf_counter()
    with pytest.raises(CapabilityError, match="dqn.*Box action"):
        block.learn(env=lqg(), store=False)
    assert time.perf_counter() - start < 2.0
    assert block.dict_of_evals == {}


@pytest.mark.parametrize("cls", [stages.ModelGenerationMushroomOnlineSAC, stages.ModelGenerationMushroomOnlineDDPG,
                                 stages.ModelGenerationMushroomOnlineGPOMDP])
def test_box_only_blocks_refuse_discrete_actions(cls):
    block = tiny(cls(metric(), "ac", verbosity=0), replay=cls is not stages.ModelGenerationMushroomOnlineGPOMDP)
    with pytest.raises(CapabilityError, match="'ac'.*Discrete action"):
        block.learn(env=cartpole(), store=False)
    with pytest.raises(CapabilityError):  # inside a pipeline too
        OnlineRLPipeline([block], eval_metric=metric(), obj_name="pipe", verbosity=0).learn(env=cartpole(),
                                                                                          store=False)


def test_the_stage_itself_refuses_a_wrong_action_space():
    params = tiny(stages.ModelGenerationMushroomOnlineSAC(metric(), "sac", verbosity=0)).stage_params()
    with pytest.raises(ArloValueError, match="SAC block 'sac' needs a Box action space"):
        stages.sac_stage(params, None, cartpole().to_spec(), 0)


def test_regressor_type_and_loop_settings_are_checked():
    with pytest.raises(ArloValueError, match="regressor_type"):
        stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn", regressor_type="generic_regressor")
    with pytest.raises(ArloValueError, match="regressor_type"):
        stages.ModelGenerationMushroomOnlinePPO(metric(), "ppo", regressor_type="q_regressor")
    with pytest.raises(ArloValueError, match="regressor_type"):
        stages.ModelGenerationMushroomOnlineSAC(metric(), "sac", regressor_type="nonsense")
    block = stages.ModelGenerationMushroomOnlinePPO(metric(), "ppo", verbosity=0)
    block.set_param_values(n_steps=100)  # n_episodes=500 is still set: ambiguous
    with pytest.raises(ArloValueError, match="exactly one of 'n_steps' and 'n_episodes'"):
        block.learn(env=lqg(), store=False)
    with pytest.raises(ArloValueError, match="no hyper-parameter 'n_stepz'"):
        block.set_param_values(n_stepz=1)


def test_nan_during_learning_raises_stage_error():
    dqn = tiny(stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn", verbosity=0))
    with pytest.raises(StageError, match="'dqn'.*(NaN|non-finite)"):
        dqn.learn(env=NaNRewardChain(), store=False)
    gp = stages.ModelGenerationMushroomOnlineGPOMDP(metric(), "gpomdp", verbosity=0)
    gp.set_param_values(n_episodes=4, n_episodes_per_fit=2, n_epochs=1)
    with pytest.raises(StageError, match="'gpomdp'"):
        gp.learn(env=NaNLQG("nan_lqg", horizon=5, verbosity=0), store=False)


class HugeRewardLQG(stages.LQG):
    """An LQG whose reward (1e300) is finite but overflows float32: the networks' weights go NaN."""

    def step(self, action):
        state, _, absorbing, info = super().step(action)
        return state, 1e300, absorbing, info


def test_weights_gone_nan_inside_a_fit_raise_stage_error():
    # torch raises ValueError (a Normal with a NaN mean) mid-epoch; the weights, not the message, classify it
    sac = tiny(stages.ModelGenerationMushroomOnlineSAC(metric(), "sac", verbosity=0))
    with pytest.raises(StageError, match="'sac': learning produced NaN or inf weights .*ValueError"):
        sac.learn(env=HugeRewardLQG("huge", horizon=5, verbosity=0), store=False)


# -- policies: module-level networks, pickling, cache, fresh process --------------------------------------

def test_default_networks_are_module_level_classes():
    for cls in (stages.ModelGenerationMushroomOnlineDQN, stages.ModelGenerationMushroomOnlinePPO,
                stages.ModelGenerationMushroomOnlineSAC, stages.ModelGenerationMushroomOnlineDDPG):
        params = cls(metric(), "b", verbosity=0).get_params()
        nets = [hp.current_actual_value for name, hp in params.items() if "network" in name]
        assert nets
        for net in nets:
            assert issubclass(net, torch.nn.Module) and "<locals>" not in net.__qualname__
            assert net.__module__ == "stages.common.networks"


@pytest.mark.slow
def test_learnt_policy_loads_and_acts_in_a_fresh_process(tmp_path):
    block = tiny(stages.ModelGenerationMushroomOnlineSAC(metric(), "sac", verbosity=0))
    out = block.learn(env=lqg(), store=False)
    states = np.linspace(-1, 1, 7).reshape(-1, 1)
    expected = out.policy.approximator.predict(states)
    path = tmp_path / "output.pkl"
    path.write_bytes(cloudpickle.dumps(out))
    code = textwrap.dedent(f"""
        import pickle, sys, numpy as np
        sys.path.insert(0, {ROOT!r})
        from arlo_dag import DiscountedReward
        out = pickle.load(open({str(path)!r}, "rb"))
        states = np.linspace(-1, 1, 7).reshape(-1, 1)
        np.save({str(tmp_path / 'actions.npy')!r}, out.policy.approximator.predict(states))
        print(DiscountedReward("dr", n_episodes=3, batch=True, verbosity=0).evaluate(out))
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert np.isfinite(float(res.stdout.strip().splitlines()[-1]))
    np.testing.assert_allclose(np.load(tmp_path / "actions.npy"), expected, rtol=1e-6)


@pytest.mark.slow
def test_pickle_holds_a_state_dict_not_the_replay_buffer():
    block = tiny(stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn", verbosity=0), n_steps=300)
    out = block.learn(env=cartpole(), store=False)
    blob = cloudpickle.dumps(out)
    assert len(blob) < 50_000  # a 16-unit network, no replay memory and no core
    again = cloudpickle.loads(blob)
    states = np.random.default_rng(0).uniform(-1, 1, (5, 2))
    np.testing.assert_allclose(again.policy.approximator.predict(states), out.policy.approximator.predict(states))
    assert [int(again.policy.draw_action(s)[0]) for s in states] == [int(out.policy.draw_action(s)[0]) for s in states]


def test_online_output_is_cached_and_reloaded(store):
    def run():
        block = tiny(stages.ModelGenerationMushroomOnlinePPO(metric(), "ppo", verbosity=0), replay=False)
        pipe = OnlineRLPipeline([block], eval_metric=metric(), obj_name="pipe", verbosity=0)
        return pipe, pipe.learn(env=lqg(), store=store, progress=False)

    _, first = run()
    pipe, second = run()
    assert pipe.last_run.hits  # loaded from the store
    assert second.policy_eval["eval_mean"] == pytest.approx(first.policy_eval["eval_mean"])
    assert second.extras["dict_of_evals"].keys() == first.extras["dict_of_evals"].keys()


# -- learning curves, deterministic output, save ------------------------------------------------------------

def test_dict_of_evals_plot_and_save(tmp_path):
    block = stages.ModelGenerationMushroomOnlineGPOMDP(metric(4), "gpomdp", checkpoint_log_path=str(tmp_path),
                                                      verbosity=0)
    block.set_param_values(n_episodes=4, n_episodes_per_fit=2, n_epochs=2)
    block.learn(env=lqg(), store=False)
    steps = sorted(block.dict_of_evals)
    assert steps == [0, 40, 80]  # horizon 10 x 4 episodes per epoch
    assert all(len(v) == 4 for v in block.dict_of_evals.values())
    html = block.plot_dict_of_evals()
    assert os.path.exists(html) and "plotly" in open(html).read(200_000).lower()
    saved = load(block.save())
    assert saved.core is None and saved.algo_object is None
    assert saved.dict_of_evals == block.dict_of_evals


@pytest.mark.slow
def test_metric_placeholder_gives_an_empty_curve():
    block = tiny(stages.ModelGenerationMushroomOnlineDDPG(SomeSpecificMetric("none"), "ddpg", verbosity=0))
    out = block.learn(env=lqg(), store=False)
    assert out.extras["dict_of_evals"] == {}
    with pytest.raises(ArloValueError, match="empty"):
        block.plot_dict_of_evals(path="unused.html")


def test_stochastic_output_policy_and_thread_setting_restored():
    before = torch.get_num_threads()
    block = tiny(stages.ModelGenerationMushroomOnlinePPO(metric(), "ppo", verbosity=0, deterministic_output_policy=False),
                 replay=False)
    out = block.learn(env=lqg(), store=False)
    assert torch.get_num_threads() == before
    from mushroom_rl.policy import GaussianTorchPolicy

    assert isinstance(out.policy.policy, GaussianTorchPolicy)
    state = np.array([0.5])
    draws = {float(out.policy.draw_action(state)[0]) for _ in range(5)}
    assert len(draws) > 1  # stochastic
    det = out.replace().make_policy_deterministic()
    assert float(det.policy.draw_action(state)[0]) == pytest.approx(float(out.policy.approximator.predict(state)[0]))


@pytest.mark.parametrize("module, block_cls, env_cls", [
    ("pipelines.online_dqn_cartpole", "ModelGenerationMushroomOnlineDQN", "BaseCartPole"),
    ("pipelines.online_sac_pendulum", "ModelGenerationMushroomOnlineSAC", "BaseInvertedPendulum"),
    ("pipelines.online_gpomdp_lqg", "ModelGenerationMushroomOnlineGPOMDP", "LQG"),
])
def test_pipeline_files_define_an_online_pipeline(module, block_cls, env_cls):
    import importlib

    mod = importlib.import_module(module)
    assert isinstance(mod.pipeline, OnlineRLPipeline)
    assert type(mod.pipeline.list_of_block_objects[-1]).__name__ == block_cls
    assert type(mod.env).__name__ == env_cls and mod.train_data is None
    mod.pipeline.pre_learn_check(env=mod.env)
    mod.pipeline.list_of_block_objects[-1].pre_learn_check(env=mod.env)  # spaces fit, loop settings valid


def test_partial_algo_params_keep_the_other_defaults():
    from arlo_dag import Integer

    block = stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn", verbosity=0, algo_params={
        "n_epochs": Integer(hp_name="n_epochs", current_actual_value=3, obj_name="e")})
    defaults = stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn_defaults", verbosity=0).get_params()
    params = block.get_params()
    assert params["n_epochs"].current_actual_value == 3
    assert set(params) == set(defaults)
    assert params["batch_size"].current_actual_value == defaults["batch_size"].current_actual_value
    steps = stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn_steps", verbosity=0, algo_params={
        "n_steps": Integer(hp_name="n_steps", current_actual_value=200, obj_name="s")}).get_params()
    assert steps["n_steps"].current_actual_value == 200 and steps["n_episodes"].current_actual_value is None
