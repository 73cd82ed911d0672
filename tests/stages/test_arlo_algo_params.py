"""Every ``algo_params`` key that ARLO's own block code takes is taken here too, and reaches the agent
(or the algorithm) where ARLO's code puts it: per block, a table of ARLO's keys with a value unlike
the default, and where that value must arrive (an argument of the MushroomRL agent's constructor, a
nested entry of one, or the stage's params).  Nothing is trained: the agents are built, and the
offline stages stop as soon as their agent is constructed."""

import functools
import inspect

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from mushroom_rl.approximators.parametric import TorchApproximator
from mushroom_rl.policy import OrnsteinUhlenbeckPolicy
from mushroom_rl.utils.optimizers import AdaptiveOptimizer
from mushroom_rl.utils.parameters import Parameter
from mushroom_rl.utils.replay_memory import ReplayMemory
from sklearn.ensemble import ExtraTreesRegressor

from arlo_dag import Categorical, DiscountedReward, Integer, Real, TabularDataSet
from arlo_dag.core.errors import ArloValueError
from arlo_dag.core.spaces import Box, Discrete
from stages import (
    LQG,
    BaseCarOnHill,
    DataGenerationMEPOL,
    DataGenerationRandomUniformPolicy,
    FeatureEngineeringFSCMI,
    FeatureEngineeringNystroemMap,
    FeatureEngineeringRFS,
)
from stages.common.networks import ActorNetwork, CriticNetwork, DQNNetwork
from stages.offline.fqi import ModelGenerationMushroomOfflineDoubleFQI, ModelGenerationMushroomOfflineFQI
from stages.offline.lspi import ModelGenerationMushroomOfflineLSPI
from stages.online.ac import (
    ModelGenerationMushroomOnlineDDPG,
    ModelGenerationMushroomOnlinePPO,
    ModelGenerationMushroomOnlineSAC,
    build_ddpg,
    build_ppo,
    build_sac,
)
from stages.online.dqn import ModelGenerationMushroomOnlineDQN, build_dqn
from stages.online.gpomdp import ModelGenerationMushroomOnlineGPOMDP, build_gpomdp
from stages.online.loop import LOOP_KEYS, loop_params


# -- distinct values: classes unlike the defaults -----------------------------------------------------
class MyActor(ActorNetwork):
    pass


class MySigmaActor(ActorNetwork):
    pass


class MyCritic(CriticNetwork):
    pass


class MyDQNNetwork(DQNNetwork):
    pass


class MyTorchApproximator(TorchApproximator):
    pass


class MyMemory(ReplayMemory):
    pass


class MyOU(OrnsteinUhlenbeckPolicy):
    pass


class MyAdaptive(AdaptiveOptimizer):
    pass


def _hp(name, value):
    """An ARLO-style hyper-parameter for ``value`` (Integer, Real or Categorical, as ARLO scripts write)."""
    if isinstance(value, bool) or value is None or not isinstance(value, (int, float)):
        return Categorical(hp_name=name, current_actual_value=value, obj_name=f"{name}_test")
    cls = Integer if isinstance(value, int) else Real
    return cls(hp_name=name, current_actual_value=value, obj_name=f"{name}_test")


def _algo_params(table):
    return {key: _hp(key, value) for key, (value, _) in table.items()}


def _dig(args, path):
    out = args
    for part in path.split("."):
        out = out[part]
    return out


class _Built(Exception):
    """Raised by a spied constructor to stop a stage once its agent's arguments are recorded."""


def _spy_init(monkeypatch, cls, stop=False):
    """Record the bound arguments of every ``cls(...)`` call (``stop``: raise _Built after recording)."""
    calls = []
    original = cls.__init__

    @functools.wraps(original)
    def init(self, *args, **kwargs):
        calls.append(dict(inspect.signature(original).bind(self, *args, **kwargs).arguments))
        if stop:
            raise _Built
        original(self, *args, **kwargs)

    monkeypatch.setattr(cls, "__init__", init)
    return calls


def _same(a, b):
    if isinstance(a, (int, float, np.ndarray)) and not isinstance(a, bool):
        return np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return a is b or a == b


def _check_reached(table, args, block_name):
    """Every key of ``table`` whose place is a path into ``args`` holds its value there."""
    for key, (value, where) in table.items():
        if where is None:
            continue
        got = _dig(args, where)
        assert _same(got, value), f"{block_name}: ARLO's key {key!r} should reach {where!r} as {value!r}, got {got!r}"


def _check_loop(block, table):
    got = loop_params(block.stage_params())
    for key in LOOP_KEYS:
        assert got[key] == table[key][0], f"loop key {key!r}: {got[key]!r} != {table[key][0]!r}"


# ARLO's loop keys, read by the training loop (Core.learn), not by the agent
LOOP = {"n_epochs": (2, None), "n_steps": (30, None), "n_steps_per_fit": (3, None), "n_episodes": (None, None),
        "n_episodes_per_fit": (None, None)}


def metric():
    return DiscountedReward(obj_name="m", n_episodes=1, batch=True, verbosity=0)


def lqg():
    return LQG(obj_name="lqg", Q=np.eye(1), R=np.eye(1), horizon=5, verbosity=0)


def car():
    return BaseCarOnHill(obj_name="car", horizon=5, verbosity=0)


# the optimiser and loss keys the actor-critic blocks share (PPO, SAC, DDPG), and the replay keys of SAC and DDPG
ACTOR_CRITIC = {
    "actor_class": (torch.optim.SGD, "actor_optimizer.class"),
    "actor_lr": (0.0123, "actor_optimizer.params.lr"),
    "critic_class": (torch.optim.RMSprop, "critic_params.optimizer.class"),
    "critic_lr": (0.0456, "critic_params.optimizer.params.lr"),
    "loss": (F.l1_loss, "critic_params.loss"),
}
REPLAY = {
    "batch_size": (9, "batch_size"),
    "initial_replay_size": (17, "initial_replay_size"),
    "max_replay_size": (999, "max_replay_size"),
    "tau": (0.01, "tau"),
}


def _built_agent_args(monkeypatch, block_cls, agent_cls, build, table, env):
    """Build a ``block_cls`` whose algo_params are ``table``'s values, then its agent for ``env``.

    Every key of ``table`` that names a place must reach it in the agent's constructor arguments, and the
    loop keys must reach the training loop.

    Args:
        monkeypatch: the test's monkeypatch (``agent_cls.__init__`` is spied on).
        block_cls: the model generation block.
        agent_cls: the MushroomRL agent class its stage builds.
        build: the stage's agent builder, called as ``build(stage_params, mdp_info, name)``.
        table: ARLO's key -> (a value unlike the default, where it must arrive or None).
        env: the environment whose MDP info the agent is built for.

    Returns:
        The block and the bound arguments of the agent's constructor.
    """
    name = agent_cls.__name__
    block = block_cls(eval_metric=metric(), obj_name=name.lower(), algo_params=_algo_params(table), verbosity=0)
    calls = _spy_init(monkeypatch, agent_cls)
    build(block.stage_params(), env.info, name.lower())
    _check_reached(table, calls[-1], name)
    _check_loop(block, table)
    return block, calls[-1]


# -- online blocks --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_dqn_takes_arlo_keys_and_they_reach_the_agent(monkeypatch):
    from mushroom_rl.algorithms.value import DQN

    table = {  # ARLO's DQN.set_params: its key -> where it puts it in DQN(...)
        "approximator": (MyTorchApproximator, "approximator"),
        "network": (MyDQNNetwork, "approximator_params.network"),
        "class": (torch.optim.SGD, "approximator_params.optimizer.class"),
        "lr": (0.0123, "approximator_params.optimizer.params.lr"),
        "loss": (F.l1_loss, "approximator_params.loss"),
        "batch_size": (7, "batch_size"),
        "target_update_frequency": (11, "target_update_frequency"),
        "replay_memory": (MyMemory, None),
        "initial_replay_size": (13, "initial_replay_size"),
        "max_replay_size": (1000, "max_replay_size"),
        "clip_reward": (True, "clip_reward"),
        "epsilon": (Parameter(value=0.3), None),
        **LOOP,
    }
    block, args = _built_agent_args(monkeypatch, ModelGenerationMushroomOnlineDQN, DQN, build_dqn, table, car())
    assert "class" not in block.get_params() and block.get_params()["optimizer"].current_actual_value is torch.optim.SGD
    assert isinstance(args["replay_memory"], MyMemory)
    assert args["policy"]._epsilon.get_value() == pytest.approx(0.3)


def test_ppo_takes_arlo_keys_and_they_reach_the_agent(monkeypatch):
    from mushroom_rl.algorithms.actor_critic import PPO
    from mushroom_rl.policy import BoltzmannTorchPolicy, GaussianTorchPolicy

    table = {
        "network": (MyActor, "critic_params.network"),
        **ACTOR_CRITIC,
        "n_epochs_policy": (3, "n_epochs_policy"),
        "batch_size": (9, "batch_size"),
        "eps_ppo": (0.3, "eps_ppo"),
        "lam": (0.8, "lam"),
        "ent_coeff": (0.01, "ent_coeff"),
        "std": (2.5, None),  # the Gaussian policy's std_0 (Box actions)
        "beta": (0.7, None),  # the Boltzmann policy's beta (Discrete actions)
        **LOOP,
    }
    gauss = _spy_init(monkeypatch, GaussianTorchPolicy)
    boltz = _spy_init(monkeypatch, BoltzmannTorchPolicy)
    block, _ = _built_agent_args(monkeypatch, ModelGenerationMushroomOnlinePPO, PPO, build_ppo, table, lqg())
    assert gauss[-1]["network"] is MyActor and gauss[-1]["std_0"] == pytest.approx(2.5)
    build_ppo(block.stage_params(), car().info, "ppo")
    assert boltz[-1]["network"] is MyActor and boltz[-1]["beta"] == pytest.approx(0.7)


def test_sac_takes_arlo_keys_and_they_reach_the_agent(monkeypatch):
    from mushroom_rl.algorithms.actor_critic import SAC

    table = {
        "actor_network_mu": (MyActor, "actor_mu_params.network"),
        "actor_network_sigma": (MySigmaActor, "actor_sigma_params.network"),
        "critic_network": (MyCritic, "critic_params.network"),
        **ACTOR_CRITIC,
        **REPLAY,
        "warmup_transitions": (5, "warmup_transitions"),
        "lr_alpha": (0.002, "lr_alpha"),
        "log_std_min": (-10.0, "log_std_min"),
        "log_std_max": (1.0, "log_std_max"),
        "target_entropy": (-2.0, "target_entropy"),
        **LOOP,
    }
    _built_agent_args(monkeypatch, ModelGenerationMushroomOnlineSAC, SAC, build_sac, table, lqg())


def test_ddpg_takes_arlo_keys_and_they_reach_the_agent(monkeypatch):
    from mushroom_rl.algorithms.actor_critic import DDPG

    table = {
        "policy_class": (MyOU, "policy_class"),
        "policy_params": ({"x0": np.array([0.5])}, None),
        "sigma": (0.3, "policy_params.sigma"),
        "theta": (0.2, "policy_params.theta"),
        "dt": (0.05, "policy_params.dt"),
        "actor_network": (MyActor, "actor_params.network"),
        "critic_network": (MyCritic, "critic_params.network"),
        **ACTOR_CRITIC,
        **REPLAY,
        "policy_delay": (2, "policy_delay"),
        **LOOP,
    }
    block, args = _built_agent_args(monkeypatch, ModelGenerationMushroomOnlineDDPG, DDPG, build_ddpg, table, lqg())
    assert block.get_params()["policy"].current_actual_value is MyOU
    assert args["policy_params"]["x0"] == pytest.approx([0.5])


def test_ddpg_policy_params_may_not_contradict_sigma_theta_dt():
    with pytest.raises(ArloValueError, match=r"'policy_params' sets 'sigma'.*algo_params\['sigma'\]"):
        ModelGenerationMushroomOnlineDDPG(eval_metric=metric(), obj_name="ddpg", verbosity=0, algo_params={
            "policy_params": _hp("policy_params", {"sigma": np.ones(1)})})
    with pytest.raises(ArloValueError, match="must be a dict"):
        ModelGenerationMushroomOnlineDDPG(eval_metric=metric(), obj_name="ddpg", verbosity=0, algo_params={
            "policy_params": _hp("policy_params", [1, 2])})
    # the same value as the hyper-parameter is no contradiction
    ModelGenerationMushroomOnlineDDPG(eval_metric=metric(), obj_name="ddpg", verbosity=0, algo_params={
        "policy_params": _hp("policy_params", {"sigma": 0.2, "theta": 0.15})})


def test_gpomdp_takes_arlo_keys_and_they_reach_the_agent(monkeypatch):
    from mushroom_rl.algorithms.policy_search import GPOMDP

    table = {
        "optimizer": (MyAdaptive, None),
        "eps": (0.05, None),
        "maximize": (False, None),  # ARLO's default dict has it; ARLO passes every other key to the optimizer
        **LOOP,
    }
    block = ModelGenerationMushroomOnlineGPOMDP(eval_metric=metric(), obj_name="gpomdp",
                                                algo_params=_algo_params(table), verbosity=0)
    opt_calls = _spy_init(monkeypatch, MyAdaptive)
    calls = _spy_init(monkeypatch, GPOMDP)
    build_gpomdp(block.stage_params(), lqg().info, "gpomdp")
    assert isinstance(calls[-1]["optimizer"], MyAdaptive)
    assert opt_calls[-1]["eps"] == pytest.approx(0.05) and opt_calls[-1]["maximize"] is False
    _check_loop(block, table)
    with pytest.raises(ArloValueError, match=r"'maximise' \(did you mean 'maximize'\?\)"):
        ModelGenerationMushroomOnlineGPOMDP(eval_metric=metric(), obj_name="g", verbosity=0,
                                            algo_params={"maximise": _hp("maximise", True)})


@pytest.mark.parametrize("block_cls, key, own", [(ModelGenerationMushroomOnlineDQN, "class", "optimizer"),
                                                 (ModelGenerationMushroomOnlineDDPG, "policy_class", "policy")])
def test_a_key_given_under_both_names_is_refused(block_cls, key, own):
    with pytest.raises(ArloValueError, match=f"both '{key}' and '{own}'"):
        block_cls(eval_metric=metric(), obj_name="b", verbosity=0,
                  algo_params={key: _hp(key, None), own: _hp(own, None)})


def test_unknown_keys_are_still_refused_with_the_closest_names():
    with pytest.raises(ArloValueError, match=r"'actor_lrr' \(did you mean 'actor_lr'"):
        ModelGenerationMushroomOnlineDDPG(eval_metric=metric(), obj_name="d", verbosity=0,
                                          algo_params={"actor_lrr": _hp("actor_lrr", 0.1)})
    with pytest.raises(ArloValueError, match=r"'policy_clas' \(did you mean .*'policy_class'"):
        ModelGenerationMushroomOnlineDDPG(eval_metric=metric(), obj_name="d", verbosity=0,
                                          algo_params={"policy_clas": _hp("policy_clas", MyOU)})


# -- offline blocks ----------------------------------------------------------------------------------------
def _discrete_action_data(n=20):
    rng = np.random.default_rng(0)
    return TabularDataSet.from_arrays(
        rng.uniform(-1, 1, (n, 2)), rng.integers(0, 2, (n, 1)), rng.normal(size=n), rng.uniform(-1, 1, (n, 2)),
        np.zeros(n), np.r_[np.zeros(n - 1), 1.0], observation_space=Box(low=-np.ones(2), high=np.ones(2)),
        action_space=Discrete(2), discrete_actions=True, discrete_observations=False, gamma=0.9, horizon=10,
        obj_name="data")


@pytest.mark.parametrize("block_cls", [ModelGenerationMushroomOfflineFQI, ModelGenerationMushroomOfflineDoubleFQI])
def test_fitted_q_takes_arlo_keys_and_they_reach_the_agent(monkeypatch, block_cls):
    from mushroom_rl.algorithms.value import FQI, DoubleFQI

    table = {  # ARLO: 'approximator', 'n_iterations' to the agent, n_train_samples kept, every other key to the regressor
        "approximator": (ExtraTreesRegressor, "approximator"),
        "n_iterations": (4, "n_iterations"),
        "n_train_samples": (300, None),
        "n_estimators": (7, "approximator_params.n_estimators"),
        "criterion": ("absolute_error", "approximator_params.criterion"),
        "min_samples_split": (5, "approximator_params.min_samples_split"),
        "n_jobs": (1, "approximator_params.n_jobs"),
    }
    block = block_cls(eval_metric=metric(), obj_name="fq", algo_params=_algo_params(table), verbosity=0)
    assert block.get_params()["n_train_samples"].current_actual_value == 300
    calls = _spy_init(monkeypatch, DoubleFQI if block_cls is ModelGenerationMushroomOfflineDoubleFQI else FQI, stop=True)
    data = _discrete_action_data()
    block.pre_learn_check(train_data=data)
    with pytest.raises(_Built):
        block.stage_function(block.stage_params(), data, None, 0)
    _check_reached(table, calls[-1], block_cls.__name__)


def test_lspi_takes_arlo_keys_and_they_reach_the_agent(monkeypatch):
    from mushroom_rl.algorithms.value import LSPI

    table = {"epsilon": (0.05, "epsilon"), "n_train_samples": (300, None)}
    block = ModelGenerationMushroomOfflineLSPI(eval_metric=metric(), obj_name="lspi", algo_params=_algo_params(table),
                                               verbosity=0)
    assert block.get_params()["n_train_samples"].current_actual_value == 300
    calls = _spy_init(monkeypatch, LSPI, stop=True)
    with pytest.raises(_Built):
        block.stage_function(block.stage_params(), _discrete_action_data(), None, 0)
    _check_reached(table, calls[-1], "LSPI")


# -- data generation and feature engineering ------------------------------------------------------------------
@pytest.mark.slow
def test_random_uniform_policy_takes_n_samples():
    block = DataGenerationRandomUniformPolicy(eval_metric=metric(), obj_name="dg", verbosity=0,
                                              algo_params={"n_samples": _hp("n_samples", 7)})
    assert len(block.learn(env=lqg(), store=False).train_data) == 7


def test_mepol_takes_every_key_arlo_reads():
    table = {"n_samples": 50, "train_steps": 3, "batch_size": 11, "create_policy_learning_rate": 0.01,
             "state_filter": [0], "zero_mean_start": 0, "hidden_sizes": [8], "activation": torch.nn.Tanh,
             "log_std_init": -1.0, "eps": 1e-10, "k": 4, "kl_threshold": 0.2, "max_off_iters": 3,
             "use_backtracking": 0, "backtrack_coeff": 3.0, "max_backtrack_try": 2, "learning_rate": 0.01,
             "num_traj": 3, "traj_len": 5, "num_epochs": 2, "optimizer": torch.optim.SGD,
             "full_entropy_traj_scale": 3, "full_entropy_k": 6}
    block = DataGenerationMEPOL(eval_metric=metric(), obj_name="mepol", verbosity=0,
                                algo_params={k: _hp(k, v) for k, v in table.items()})
    params = block.stage_params()
    for key, value in table.items():
        got = params["block_full_entropy_k"] if key == "full_entropy_k" else params[key]
        assert _same(got, value), f"MEPOL: {key!r} reached the stage as {got!r}"


@pytest.mark.parametrize("block_cls, table", [
    (FeatureEngineeringRFS, {"threshold": 0.3, "n_recursions": 4, "feature_selector": ExtraTreesRegressor(n_estimators=3)}),
    (FeatureEngineeringFSCMI, {"threshold": 0.3, "k": 3}),
])
def test_feature_selection_blocks_take_arlo_keys(block_cls, table):
    block = block_cls(eval_metric=metric(), obj_name="fe", verbosity=0,
                      algo_params={k: _hp(k, v) for k, v in table.items()})
    params = block.stage_params()
    for key, value in table.items():
        if hasattr(value, "get_params"):  # a regressor object: a copy of it
            assert type(params[key]) is type(value) and params[key].get_params() == value.get_params()
        else:
            assert params[key] == value


def test_nystroem_takes_every_nystroem_argument():
    table = {"kernel": "poly", "gamma": 0.5, "coef0": 2.0, "degree": 2, "kernel_params": None,
             "n_components": 3, "random_state": 5, "n_jobs": 1}  # ARLO passes algo_params to Nystroem(**...)
    block = FeatureEngineeringNystroemMap(eval_metric=metric(), obj_name="nys", verbosity=0,
                                          algo_params={k: _hp(k, v) for k, v in table.items()})
    out = block.learn(train_data=_discrete_action_data(), store=False)
    assert out.extras["nystroem"].get_params() == {**out.extras["nystroem"].get_params(), **table}
