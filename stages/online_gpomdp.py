"""ModelGenerationMushroomOnlineGPOMDP (§14.7): MushroomRL's GPOMDP policy gradient.

The default policy is a ``StateStdGaussianPolicy`` whose mean is a ``LinearApproximator`` of the
state (as the reference) and whose standard deviation is :class:`AffineStd` (``|W s + b|``
initialised to ``W = 0``, ``b = std_0``): a linear standard deviation without a bias is zero at the
origin, where the LQG spends its time.  Both are plain numpy, so the policy pickles anywhere.
"""

import copy

import numpy as np
from mushroom_rl.approximators import Regressor
from mushroom_rl.approximators.parametric import LinearApproximator
from mushroom_rl.policy import StateStdGaussianPolicy
from mushroom_rl.utils.optimizers import AdaptiveOptimizer

from arlo_dag import Capabilities, Categorical, Real, stage
from arlo_dag.core.errors import ArloValueError

from .online_common import ModelGenerationMushroomOnline, default_loop_params, hp
from .online_loop import AgentBundle, run_online_training

__all__ = ["ModelGenerationMushroomOnlineGPOMDP", "AffineStd", "gpomdp_stage", "build_gpomdp"]


class AffineStd:
    """A standard deviation ``W s + b`` per action dimension (MushroomRL regressor interface).

    Args:
        input_shape (tuple), output_shape (tuple), std_0 (float, 1.0): the initial ``b``.
    """

    def __init__(self, input_shape, output_shape, std_0=1.0):
        self.n_in, self.n_out = int(np.prod(input_shape)), int(np.prod(output_shape))
        self._w = np.concatenate([np.zeros(self.n_out * self.n_in), np.full(self.n_out, float(std_0))])

    def _split(self):
        W = self._w[: self.n_out * self.n_in].reshape(self.n_out, self.n_in)
        return W, self._w[self.n_out * self.n_in:]

    def predict(self, x, **kwargs):
        W, b = self._split()
        x = np.asarray(x, dtype=float)
        return x @ W.T + b if x.ndim > 1 else W @ x + b

    @property
    def weights_size(self):
        return self._w.size

    def get_weights(self):
        return self._w.copy()

    def set_weights(self, w):
        self._w = np.asarray(w, dtype=float).copy()

    def diff(self, state, action=None):
        """Jacobian ``(n_weights, n_out)`` (``(n_weights,)`` for one output), as LinearApproximator."""
        s = np.asarray(state, dtype=float).ravel()
        jac = np.zeros((self.weights_size, self.n_out))
        for j in range(self.n_out):
            jac[j * self.n_in:(j + 1) * self.n_in, j] = s
            jac[self.n_out * self.n_in + j, j] = 1.0
        return jac[:, 0] if self.n_out == 1 else jac


def build_gpomdp(params, mdp_info, name):
    """The GPOMDP agent; the policy's mean weights start at 0.

    Raises:
        ArloValueError: a Discrete action space (the Gaussian policy needs Box actions).
    """
    from mushroom_rl.algorithms.policy_search import GPOMDP

    if hasattr(mdp_info.action_space, "n"):
        raise ArloValueError(f"GPOMDP block '{name}' needs a Box action space, got Discrete.")
    obs, act = tuple(mdp_info.observation_space.shape), tuple(mdp_info.action_space.shape)
    policy = params["policy"]
    if isinstance(policy, type):
        mu = Regressor(params["approximator"], input_shape=obs, output_shape=act)
        policy = policy(mu, AffineStd(obs, act, std_0=float(params["std_0"])))
    else:
        policy = copy.deepcopy(policy)
    optimizer = params["optimizer"]
    optimizer = optimizer(eps=float(params["eps"])) if isinstance(optimizer, type) else copy.deepcopy(optimizer)
    agent = GPOMDP(mdp_info, policy, optimizer)
    mu = policy._mu_approximator

    def make_policy():
        return copy.deepcopy(policy), copy.deepcopy(mu)

    return AgentBundle(agent=agent, make_policy=make_policy, weights=lambda: [policy.get_weights()])


@stage(version="1")
def gpomdp_stage(params, data, env, seed):
    """GPOMDP on ``env`` (see :func:`stages.online_loop.run_online_training`)."""
    return run_online_training(params, env, seed, build_gpomdp)


class ModelGenerationMushroomOnlineGPOMDP(ModelGenerationMushroomOnline):
    """GPOMDP (§14.7): Box actions only; ``regressor_type`` 'generic_regressor'.

    Args:
        algo_params (dict, None): defaults (the reference's): ``policy`` StateStdGaussianPolicy,
            ``approximator`` LinearApproximator (the mean), ``optimizer`` AdaptiveOptimizer, ``eps`` 1e-2,
            ``std_0`` 1.0 (initial standard deviation, an arlo_dag addition), ``n_epochs`` 10,
            ``n_steps`` None, ``n_steps_per_fit`` None, ``n_episodes`` 500, ``n_episodes_per_fit`` 50.
        (and the :class:`~stages.online_common.ModelGenerationMushroomOnline` arguments; the unit
        arguments after ``seeder`` by keyword, passed on as ``**unit_args``)
    """

    capabilities = Capabilities(online=True, offline=False, discrete_actions=False)
    supported_regressor_types = ("generic_regressor",)
    stage_function = staticmethod(gpomdp_stage)

    def __init__(self, eval_metric, obj_name, regressor_type="generic_regressor", seeder=2, algo_params=None,
                 deterministic_output_policy=True, **unit_args):
        from mushroom_rl.algorithms.policy_search import GPOMDP

        self.model = GPOMDP
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, regressor_type=regressor_type, seeder=seeder,
                         algo_params=algo_params, deterministic_output_policy=deterministic_output_policy,
                         **unit_args)

    def default_algo_params(self):
        n = self.obj_name
        return {
            "policy": hp(Categorical, "policy", StateStdGaussianPolicy, n),
            "approximator": hp(Categorical, "approximator", LinearApproximator, n),
            "optimizer": hp(Categorical, "optimizer", AdaptiveOptimizer, n),
            "eps": hp(Real, "eps", 1e-2, n, range_of_values=[1e-5, 1.0]),
            "std_0": hp(Real, "std_0", 1.0, n, range_of_values=[1e-3, 100.0]),
            **default_loop_params(n),
        }
