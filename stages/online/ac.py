"""Actor-critic online blocks: PPO, SAC, DDPG (MushroomRL's deep actor-critic agents).

Every network is a module-level class of :mod:`stages.common.networks` (one hidden layer of
``n_features`` = 16 ReLU units by default), so learnt policies pickle and load in any process.
The output approximator is a :class:`~stages.common.networks.TorchPredictor` giving the deterministic
action (PPO: the Gaussian mean or the arg-max of the logits; SAC: the tanh-squashed mean; DDPG: the
actor's output).
"""

import copy

import numpy as np
import torch
import torch.nn.functional as F
from mushroom_rl.policy import BoltzmannTorchPolicy, GaussianTorchPolicy, OrnsteinUhlenbeckPolicy

from arlo_dag import Capabilities, Categorical, Integer, Real, stage
from arlo_dag.core.errors import ArloValueError

from ..common.networks import ActorNetwork, CriticNetwork, TorchPredictor
from .base import ModelGenerationMushroomOnline, online_defaults
from .loop import AgentBundle, run_online_training

__all__ = ["ModelGenerationMushroomOnlineAC", "ModelGenerationMushroomOnlinePPO", "ModelGenerationMushroomOnlineSAC",
           "ModelGenerationMushroomOnlineDDPG", "ppo_stage", "sac_stage", "ddpg_stage", "build_ppo", "build_sac",
           "build_ddpg"]


def _shapes(mdp_info):
    obs = tuple(mdp_info.observation_space.shape)
    discrete = hasattr(mdp_info.action_space, "n")
    act = (int(mdp_info.action_space.n),) if discrete else tuple(mdp_info.action_space.shape)
    return obs, act, discrete


def _require_box(mdp_info, name, algo):
    if hasattr(mdp_info.action_space, "n"):
        raise ArloValueError(f"{algo} block '{name}' needs a Box action space, got Discrete.")


def _optimizer(params, prefix):
    return {"class": params[f"{prefix}_class"], "params": {"lr": float(params[f"{prefix}_lr"])}}


def _net_weights(*networks):
    return lambda: [p.detach().numpy() for net in networks for p in net.parameters()]


def build_ppo(params, mdp_info, name):
    """The PPO agent: GaussianTorchPolicy(std_0) on Box actions, BoltzmannTorchPolicy(beta) on Discrete ones."""
    from mushroom_rl.algorithms.actor_critic import PPO

    obs, act, discrete = _shapes(mdp_info)
    n_features = int(params["n_features"])
    policy_cls = params["policy"]
    if policy_cls is None:
        policy_cls = BoltzmannTorchPolicy if discrete else GaussianTorchPolicy
    if isinstance(policy_cls, type) and issubclass(policy_cls, BoltzmannTorchPolicy):
        policy = policy_cls(params["network"], obs, act, beta=float(params["beta"]), n_features=n_features)
    elif isinstance(policy_cls, type):
        policy = policy_cls(params["network"], obs, act, std_0=float(params["std_0"]), n_features=n_features)
    else:
        policy = copy.deepcopy(policy_cls)
    critic_params = {"network": params["network"], "optimizer": _optimizer(params, "critic"), "loss": params["loss"],
                     "n_features": n_features, "batch_size": int(params["batch_size"]), "input_shape": obs,
                     "output_shape": (1,)}
    agent = PPO(mdp_info, policy, actor_optimizer=_optimizer(params, "actor"), critic_params=critic_params,
                n_epochs_policy=int(params["n_epochs_policy"]), batch_size=int(params["batch_size"]),
                eps_ppo=float(params["eps_ppo"]), lam=float(params["lam"]), ent_coeff=float(params["ent_coeff"]))
    if isinstance(policy, BoltzmannTorchPolicy):
        network, output = policy._logits.model.network, "argmax"
    else:
        network, output = policy._mu.model.network, "identity"
    n_actions = act[0] if discrete else None

    def make_policy():
        return agent.policy, TorchPredictor(network, output=output, n_actions=n_actions)

    return AgentBundle(agent=agent, make_policy=make_policy, weights=_net_weights(network))


def build_sac(params, mdp_info, name):
    """The SAC agent (tanh-squashed Gaussian actor, twin critics)."""
    from mushroom_rl.algorithms.actor_critic import SAC

    _require_box(mdp_info, name, "SAC")
    obs, act, _ = _shapes(mdp_info)
    n_features = int(params["n_features"])
    mu_params = {"network": params["actor_network_mu"], "n_features": n_features, "input_shape": obs,
                 "output_shape": act}
    sigma_params = {"network": params["actor_network_sigma"], "n_features": n_features, "input_shape": obs,
                    "output_shape": act}
    critic_params = {"network": params["critic_network"], "optimizer": _optimizer(params, "critic"),
                     "loss": params["loss"], "n_features": n_features, "input_shape": (obs[0] + act[0],),
                     "output_shape": (1,)}
    target_entropy = params["target_entropy"]
    agent = SAC(mdp_info, mu_params, sigma_params, _optimizer(params, "actor"), critic_params,
                batch_size=int(params["batch_size"]), initial_replay_size=int(params["initial_replay_size"]),
                max_replay_size=int(params["max_replay_size"]), warmup_transitions=int(params["warmup_transitions"]),
                tau=float(params["tau"]), lr_alpha=float(params["lr_alpha"]),
                log_std_min=float(params["log_std_min"]), log_std_max=float(params["log_std_max"]),
                target_entropy=None if target_entropy is None else float(target_entropy))
    network = agent.policy._mu_approximator.model.network
    sigma_net = agent.policy._sigma_approximator.model.network
    low, high = mdp_info.action_space.low, mdp_info.action_space.high

    def make_policy():
        return agent.policy, TorchPredictor(network, output="tanh", low=low, high=high)

    return AgentBundle(agent=agent, make_policy=make_policy, initial_replay_size=int(params["initial_replay_size"]),
                       weights=_net_weights(network, sigma_net))


def build_ddpg(params, mdp_info, name):
    """The DDPG agent; the exploration policy (``params['policy']``, MushroomRL's ``policy_class``) gets
    ``params['policy_params']`` (when given) with ``sigma`` (``params['sigma']`` on every action
    dimension), ``theta`` and ``dt``."""
    from mushroom_rl.algorithms.actor_critic import DDPG

    _require_box(mdp_info, name, "DDPG")
    obs, act, _ = _shapes(mdp_info)
    n_features = int(params["n_features"])
    sigma = np.broadcast_to(np.asarray(params["sigma"], dtype=float), act).copy()
    policy_params = {**copy.deepcopy(params.get("policy_params") or {}),
                     "sigma": sigma, "theta": float(params["theta"]), "dt": float(params["dt"])}
    actor_params = {"network": params["actor_network"], "n_features": n_features, "input_shape": obs,
                    "output_shape": act}
    critic_params = {"network": params["critic_network"], "optimizer": _optimizer(params, "critic"),
                     "loss": params["loss"], "n_features": n_features, "input_shape": (obs[0] + act[0],),
                     "output_shape": (1,)}
    agent = DDPG(mdp_info, params["policy"], policy_params, actor_params, _optimizer(params, "actor"), critic_params,
                 batch_size=int(params["batch_size"]), initial_replay_size=int(params["initial_replay_size"]),
                 max_replay_size=int(params["max_replay_size"]), tau=float(params["tau"]),
                 policy_delay=int(params["policy_delay"]))
    network = agent._actor_approximator.model.network

    def make_policy():
        return agent.policy, TorchPredictor(network, output="identity")

    return AgentBundle(agent=agent, make_policy=make_policy, initial_replay_size=int(params["initial_replay_size"]),
                       weights=_net_weights(network))


@stage(version="1")
def ppo_stage(params, data, env, seed, context=None):
    """PPO on ``env`` (see :func:`stages.online.loop.run_online_training`)."""
    return run_online_training(params, env, seed, build_ppo, context)


@stage(version="1")
def sac_stage(params, data, env, seed, context=None):
    """SAC on ``env`` (see :func:`stages.online.loop.run_online_training`)."""
    return run_online_training(params, env, seed, build_sac, context)


@stage(version="1")
def ddpg_stage(params, data, env, seed, context=None):
    """DDPG on ``env`` (see :func:`stages.online.loop.run_online_training`)."""
    return run_online_training(params, env, seed, build_ddpg, context)


class ModelGenerationMushroomOnlineAC(ModelGenerationMushroomOnline):
    """Base of the actor-critic blocks; ``regressor_type`` must be 'generic_regressor'.

    Args: those of :class:`~stages.online.base.ModelGenerationMushroomOnline`; the unit arguments after
    ``seeder`` by keyword, passed on as ``**unit_args``.
    """

    supported_regressor_types = ("generic_regressor",)

    @staticmethod
    def _common(actor_lr, critic_lr, batch_size):
        """The rows (see :func:`~stages.online.base.hp_table`) every actor-critic block has."""
        return {
            "n_features": (Integer, 16, [2, 512]),
            "actor_class": (Categorical, torch.optim.Adam),
            "actor_lr": (Real, actor_lr, [1e-6, 1.0]),
            "critic_class": (Categorical, torch.optim.Adam),
            "critic_lr": (Real, critic_lr, [1e-6, 1.0]),
            "loss": (Categorical, F.mse_loss),
            "batch_size": (Integer, batch_size, [1, 4096]),
        }


class ModelGenerationMushroomOnlinePPO(ModelGenerationMushroomOnlineAC):
    """PPO: Box or Discrete actions.

    Args:
        algo_params (dict, None): defaults (the reference's): ``policy`` None (GaussianTorchPolicy with
            ``std_0`` 1 on Box actions, BoltzmannTorchPolicy with ``beta`` 0.001 on Discrete ones),
            ``network`` :class:`~stages.common.networks.ActorNetwork` (``n_features`` 16), ``actor_class`` Adam,
            ``actor_lr`` 3e-4, ``critic_class`` Adam, ``critic_lr`` 3e-4, ``loss`` mse_loss,
            ``n_epochs_policy`` 10, ``batch_size`` 64, ``eps_ppo`` 0.2, ``lam`` 0.95, ``ent_coeff`` 0,
            ``n_epochs`` 10, ``n_steps`` None, ``n_steps_per_fit`` None, ``n_episodes`` 500,
            ``n_episodes_per_fit`` 50.  ARLO's code names the Gaussian policy's initial standard
            deviation ``'std'``: that key is taken for ``std_0``.

    Budget points (see :class:`~stages.online.base.ModelGenerationMushroomOnline`): the policy and
    value networks with their optimisers' state and the iteration counter (PPO has no replay memory: each
    fit uses only its own epoch's transitions), beside the environment, step counter and generators.
    """

    capabilities = Capabilities(online=True, offline=False)
    stage_function = staticmethod(ppo_stage)
    model_path = "mushroom_rl.algorithms.actor_critic.PPO"
    param_aliases = {"std": "std_0"}  # the name ARLO's code maps

    def default_algo_params(self):
        return online_defaults(self.obj_name, {
            "policy": (Categorical, None),
            "std_0": (Real, 1.0, [1e-3, 100.0]),
            "beta": (Real, 0.001, [1e-4, 100.0]),
            "network": (Categorical, ActorNetwork),
            **self._common(0.0003, 0.0003, 64),
            "n_epochs_policy": (Integer, 10, [1, 100]),
            "eps_ppo": (Real, 0.2, [0.01, 1.0]),
            "lam": (Real, 0.95, [0.0, 1.0]),
            "ent_coeff": (Real, 0.0, [0.0, 1.0]),
        })


class ModelGenerationMushroomOnlineSAC(ModelGenerationMushroomOnlineAC):
    """SAC: Box actions only (Discrete ones raise :class:`arlo_dag.CapabilityError` before learning).

    Args:
        algo_params (dict, None): defaults (the reference's): ``actor_network_mu``,
            ``actor_network_sigma`` :class:`~stages.common.networks.ActorNetwork`, ``critic_network``
            :class:`~stages.common.networks.CriticNetwork` (``n_features`` 16), ``actor_class`` Adam,
            ``actor_lr`` 3e-4, ``critic_class`` Adam, ``critic_lr`` 3e-4, ``loss`` mse_loss,
            ``batch_size`` 256, ``initial_replay_size`` 50000, ``max_replay_size`` 1000000,
            ``warmup_transitions`` 100, ``tau`` 0.005, ``lr_alpha`` 3e-4, ``log_std_min`` -20,
            ``log_std_max`` 2, ``target_entropy`` None, ``n_epochs`` 10, ``n_steps`` None,
            ``n_steps_per_fit`` None, ``n_episodes`` 500, ``n_episodes_per_fit`` 50.

    Budget points (see :class:`~stages.online.base.ModelGenerationMushroomOnline`): the actor, the
    twin critics and their target networks, the optimisers' state, the entropy temperature
    (``log_alpha``) with its optimiser, and the replay memory (filled slots only), beside the
    environment, step counter and generators.
    """

    capabilities = Capabilities(online=True, offline=False, discrete_actions=False)
    stage_function = staticmethod(sac_stage)
    model_path = "mushroom_rl.algorithms.actor_critic.SAC"

    def default_algo_params(self):
        return online_defaults(self.obj_name, {
            "actor_network_mu": (Categorical, ActorNetwork),
            "actor_network_sigma": (Categorical, ActorNetwork),
            "critic_network": (Categorical, CriticNetwork),
            **self._common(0.0003, 0.0003, 256),
            "initial_replay_size": (Integer, 50000, [1, 10**7]),
            "max_replay_size": (Integer, 1000000, [1, 10**8]),
            "warmup_transitions": (Integer, 100, [0, 10**7]),
            "tau": (Real, 0.005, [1e-4, 1.0]),
            "lr_alpha": (Real, 0.0003, [1e-6, 1.0]),
            "log_std_min": (Real, -20.0, [-50.0, 0.0]),
            "log_std_max": (Real, 2.0, [-5.0, 10.0]),
            "target_entropy": (Categorical, None),
        })


class ModelGenerationMushroomOnlineDDPG(ModelGenerationMushroomOnlineAC):
    """DDPG: Box actions only (Discrete ones raise :class:`arlo_dag.CapabilityError` before learning).

    Args:
        algo_params (dict, None): defaults (the reference's): ``policy`` OrnsteinUhlenbeckPolicy with
            ``sigma`` 0.2 (on every action dimension), ``theta`` 0.15, ``dt`` 1e-2; ``actor_network``
            :class:`~stages.common.networks.ActorNetwork`, ``critic_network``
            :class:`~stages.common.networks.CriticNetwork` (``n_features`` 16), ``actor_class`` Adam,
            ``actor_lr`` 1e-3, ``critic_class`` Adam, ``critic_lr`` 1e-3, ``loss`` mse_loss,
            ``batch_size`` 100, ``initial_replay_size`` 50000, ``max_replay_size`` 1000000,
            ``tau`` 0.005, ``policy_delay`` 1, ``n_epochs`` 10, ``n_steps`` None,
            ``n_steps_per_fit`` None, ``n_episodes`` 500, ``n_episodes_per_fit`` 50.
            As ARLO's code, it also takes ``'policy_class'`` (the key of MushroomRL's DDPG argument)
            for ``policy``, and ``'policy_params'`` (optional, a dict): further keyword arguments of
            the policy class (e.g. ``x0``), to which ``sigma``, ``theta`` and ``dt`` are added, as
            ARLO builds them.

    Budget points (see :class:`~stages.online.base.ModelGenerationMushroomOnline`): the actor and
    critic with their target networks, the optimisers' state, the fit counter (for ``policy_delay``),
    the exploration policy with its Ornstein-Uhlenbeck noise state, and the replay memory (filled slots
    only), beside the environment, step counter and generators.

    Raises:
        ArloValueError: ``policy_params`` not a dict, or setting ``sigma``, ``theta`` or ``dt`` to
            another value than those hyper-parameters (set the hyper-parameters instead): at
            construction or ``set_params()``.
    """

    capabilities = Capabilities(online=True, offline=False, discrete_actions=False)
    stage_function = staticmethod(ddpg_stage)
    model_path = "mushroom_rl.algorithms.actor_critic.DDPG"
    param_aliases = {"policy_class": "policy"}  # the name ARLO's code (and MushroomRL's DDPG) uses
    extra_params = ("policy_params",)

    def set_params(self, new_params):
        ok = super().set_params(new_params)
        self._check_policy_params()
        return ok

    def _check_policy_params(self):
        given = self.algo_params.get("policy_params")
        extra = getattr(given, "current_actual_value", None)
        if extra is None:
            return
        if not isinstance(extra, dict):
            raise ArloValueError(f"DDPG block '{self.obj_name}': 'policy_params' must be a dict of keyword arguments "
                                 f"of the policy class, got {type(extra).__name__} {extra!r:.60}.")
        for key in ("sigma", "theta", "dt"):
            if key not in extra:
                continue
            own = self.algo_params[key].current_actual_value
            if not np.allclose(np.asarray(extra[key], dtype=float), np.asarray(own, dtype=float)):
                raise ArloValueError(f"DDPG block '{self.obj_name}': 'policy_params' sets {key!r} to {extra[key]!r} "
                                     f"but the block builds the policy's {key!r} from its {key!r} hyper-parameter "
                                     f"({own!r}), as ARLO does: set algo_params[{key!r}] instead.")

    def default_algo_params(self):
        return online_defaults(self.obj_name, {
            "policy": (Categorical, OrnsteinUhlenbeckPolicy),
            "sigma": (Real, 0.2, [0.0, 10.0]),
            "theta": (Real, 0.15, [0.0, 10.0]),
            "dt": (Real, 1e-2, [1e-4, 1.0]),
            "actor_network": (Categorical, ActorNetwork),
            "critic_network": (Categorical, CriticNetwork),
            **self._common(0.001, 0.001, 100),
            "initial_replay_size": (Integer, 50000, [1, 10**7]),
            "max_replay_size": (Integer, 1000000, [1, 10**8]),
            "tau": (Real, 0.005, [1e-4, 1.0]),
            "policy_delay": (Integer, 1, [1, 100]),
        })
