"""ModelGenerationMushroomOnlineDQN: MushroomRL's DQN behind the pure-stage contract."""

import copy

import torch
import torch.nn.functional as F
from mushroom_rl.approximators.parametric import TorchApproximator
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import LinearParameter, Parameter
from mushroom_rl.utils.replay_memory import ReplayMemory

from arlo_dag import Capabilities, Categorical, Integer, Real, stage
from arlo_dag.core.errors import ArloValueError

from ..common.networks import DQNNetwork, TorchPredictor
from .base import ModelGenerationMushroomOnline, online_defaults
from .loop import AgentBundle, run_online_training

__all__ = ["ModelGenerationMushroomOnlineDQN", "dqn_stage", "build_dqn"]


def build_dqn(params, mdp_info, name):
    """The DQN agent of ``params`` on ``mdp_info`` (a fresh copy of every mutable value).

    Raises:
        ArloValueError: a non-Discrete action space.
    """
    from mushroom_rl.algorithms.value import DQN

    if not hasattr(mdp_info.action_space, "n"):
        raise ArloValueError(f"DQN block '{name}' needs a Discrete action space, got "
                             f"{type(mdp_info.action_space).__name__}.")
    n_actions = int(mdp_info.action_space.n)
    epsilon = copy.deepcopy(params["epsilon"])
    policy = params["policy"]
    policy = policy(epsilon=epsilon) if isinstance(policy, type) else copy.deepcopy(policy)
    approximator_params = {
        "network": params["network"], "n_features": int(params["n_features"]),
        "optimizer": {"class": params["optimizer"], "params": {"lr": float(params["lr"])}},
        "loss": params["critic_loss"], "input_shape": tuple(mdp_info.observation_space.shape),
        "output_shape": (n_actions,), "n_actions": n_actions,
    }
    initial, maximum = int(params["initial_replay_size"]), int(params["max_replay_size"])
    memory = params["replay_memory"]
    memory = memory(initial, maximum) if isinstance(memory, type) else copy.deepcopy(memory)
    agent = DQN(mdp_info, policy, params["approximator"], approximator_params=approximator_params,
                batch_size=int(params["batch_size"]), target_update_frequency=int(params["target_update_frequency"]),
                replay_memory=memory, initial_replay_size=initial, max_replay_size=maximum,
                clip_reward=bool(params["clip_reward"]))
    network = agent.approximator.model.network

    def make_policy():
        approx = TorchPredictor(network, output="identity", n_actions=n_actions)
        greedy = EpsGreedy(epsilon=Parameter(0.0))
        greedy.set_q(approx)
        return greedy, approx

    return AgentBundle(agent=agent, make_policy=make_policy, initial_replay_size=initial,
                       weights=lambda: [p.detach().numpy() for p in network.parameters()])


@stage(version="1")
def dqn_stage(params, data, env, seed, context=None):
    """DQN on ``env`` (see :func:`stages.online.loop.run_online_training`); ``data`` is unused."""
    return run_online_training(params, env, seed, build_dqn, context)


class ModelGenerationMushroomOnlineDQN(ModelGenerationMushroomOnline):
    """DQN, MushroomRL's ``DQN`` on ``Core``.

    Works on Discrete action spaces only (a Box one raises :class:`arlo_dag.CapabilityError` before
    learning).  ``regressor_type`` must be 'q_regressor' (the default).

    Args:
        algo_params (dict, None): flat dict of hyper-parameters; defaults (the reference's):
            ``epsilon`` LinearParameter(value=1, threshold_value=0.01, n=1000000), ``policy`` EpsGreedy,
            ``approximator`` TorchApproximator, ``network`` :class:`~stages.common.networks.DQNNetwork`
            (one hidden layer, ``n_features`` 16 ReLU units), ``optimizer`` torch.optim.Adam, ``lr`` 1e-4,
            ``critic_loss`` smooth_l1_loss, ``batch_size`` 32, ``target_update_frequency`` 250,
            ``replay_memory`` ReplayMemory, ``initial_replay_size`` 50000, ``max_replay_size`` 1000000,
            ``clip_reward`` False, ``n_epochs`` 10, ``n_steps`` None, ``n_steps_per_fit`` None,
            ``n_episodes`` 500, ``n_episodes_per_fit`` 50.  ARLO's code names the optimizer
            ``'class'`` and the loss ``'loss'``: those keys are taken for ``optimizer`` and
            ``critic_loss``.
        (and the :class:`~stages.online.base.ModelGenerationMushroomOnline` arguments; the unit
        arguments after ``seeder`` by keyword, passed on as ``**unit_args``)

    Budget points (see :class:`~stages.online.base.ModelGenerationMushroomOnline`): the Q-network and
    its target network (they differ between target updates), the optimiser's state, the replay memory
    (filled slots only), the epsilon schedule and the update counter, beside the environment, step
    counter and generators; the epoch's greedy policy once, as an evaluation point.
    """

    capabilities = Capabilities(online=True, offline=False, box_actions=False)
    supported_regressor_types = ("q_regressor",)
    stage_function = staticmethod(dqn_stage)
    model_path = "mushroom_rl.algorithms.value.DQN"
    param_aliases = {"class": "optimizer", "loss": "critic_loss"}  # the names ARLO's code maps

    def __init__(self, eval_metric, obj_name, regressor_type="q_regressor", seeder=2, algo_params=None,
                 deterministic_output_policy=True, **unit_args):  # the base's, with DQN's default regressor_type
        super().__init__(eval_metric, obj_name, regressor_type, seeder, algo_params, deterministic_output_policy,
                         **unit_args)

    def default_algo_params(self):
        return online_defaults(self.obj_name, {
            "epsilon": (Categorical, LinearParameter(value=1, threshold_value=0.01, n=1000000)),
            "policy": (Categorical, EpsGreedy),
            "approximator": (Categorical, TorchApproximator),
            "network": (Categorical, DQNNetwork),
            "n_features": (Integer, 16, [2, 512]),
            "optimizer": (Categorical, torch.optim.Adam),
            "lr": (Real, 0.0001, [1e-6, 1.0]),
            "critic_loss": (Categorical, F.smooth_l1_loss),
            "batch_size": (Integer, 32, [1, 4096]),
            "target_update_frequency": (Integer, 250, [1, 10**6]),
            "replay_memory": (Categorical, ReplayMemory),
            "initial_replay_size": (Integer, 50000, [1, 10**7]),
            "max_replay_size": (Integer, 1000000, [1, 10**8]),
            "clip_reward": (Categorical, False, [True, False]),
        })
