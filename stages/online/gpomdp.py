"""ModelGenerationMushroomOnlineGPOMDP: MushroomRL's GPOMDP policy gradient.

The default policy is a ``StateStdGaussianPolicy`` whose mean is a ``LinearApproximator`` of the
state (as the reference) and whose standard deviation is :class:`AffineStd` (``|W s + b|``
initialised to ``W = 0``, ``b = std_0``): a linear standard deviation without a bias is zero at the
origin, where the LQG spends its time.  Both are plain numpy, so the policy pickles anywhere.
"""

import copy
import inspect

import numpy as np
from mushroom_rl.approximators import Regressor
from mushroom_rl.approximators.parametric import LinearApproximator
from mushroom_rl.policy import StateStdGaussianPolicy
from mushroom_rl.utils.optimizers import AdaptiveOptimizer

from arlo_dag import Capabilities, Categorical, Real, stage
from arlo_dag.core.errors import ArloValueError

from .base import ModelGenerationMushroomOnline, online_defaults
from .loop import LOOP_KEYS, AgentBundle, run_online_training

__all__ = ["ModelGenerationMushroomOnlineGPOMDP", "AffineStd", "gpomdp_stage", "build_gpomdp", "optimizer_keywords",
           "GPOMDP_OWN_KEYS"]

# The keys of a GPOMDP algo_params that are the block's own; every other one (``eps`` included) is a
# keyword argument of the optimizer class.
GPOMDP_OWN_KEYS = ("policy", "approximator", "optimizer", "std_0", *LOOP_KEYS)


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
    if isinstance(optimizer, type):
        kwargs = optimizer_keywords(params)
        if "eps" in kwargs:
            if _takes_keyword(optimizer, "eps"):
                kwargs["eps"] = float(kwargs["eps"])
            else:  # the default 'eps' of an optimizer class that has none (AdamOptimizer takes lr)
                del kwargs["eps"]
        optimizer = optimizer(**kwargs)
    else:
        optimizer = copy.deepcopy(optimizer)
    agent = GPOMDP(mdp_info, policy, optimizer)
    mu = policy._mu_approximator

    def make_policy():
        return copy.deepcopy(policy), copy.deepcopy(mu)

    return AgentBundle(agent=agent, make_policy=make_policy, weights=lambda: [policy.get_weights()])


def _takes_keyword(cls, name):
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        return True
    return name in sig.parameters or any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())


def optimizer_keywords(params):
    """The keyword arguments of GPOMDP's optimizer class in ``params``: ``eps`` and every key that is
    not one of the block's own (as ARLO's code, which passes them all to the optimizer)."""
    return {k: v for k, v in params.items() if k not in GPOMDP_OWN_KEYS and not k.startswith("block_")}


@stage(version="1")
def gpomdp_stage(params, data, env, seed, context=None):
    """GPOMDP on ``env`` (see :func:`stages.online.loop.run_online_training`)."""
    return run_online_training(params, env, seed, build_gpomdp, context)


class ModelGenerationMushroomOnlineGPOMDP(ModelGenerationMushroomOnline):
    """GPOMDP: Box actions only; ``regressor_type`` 'generic_regressor'.

    Args:
        algo_params (dict, None): defaults (the reference's): ``policy`` StateStdGaussianPolicy,
            ``approximator`` LinearApproximator (the mean), ``optimizer`` AdaptiveOptimizer, ``eps`` 1e-2,
            ``std_0`` 1.0 (initial standard deviation, an arlo_dag addition), ``n_epochs`` 10,
            ``n_steps`` None, ``n_steps_per_fit`` None, ``n_episodes`` 500, ``n_episodes_per_fit`` 50.
            As in ARLO's code, ``eps`` and any other key that is a keyword argument of the
            ``optimizer`` class (AdaptiveOptimizer's ``maximize``) go to the optimizer.
        (and the :class:`~stages.online.base.ModelGenerationMushroomOnline` arguments; the unit
        arguments after ``seeder`` by keyword, passed on as ``**unit_args``)

    Budget points (see :class:`~stages.online.base.ModelGenerationMushroomOnline`): the policy's
    weights, the optimiser's state and the gradient estimate's running sums and baselines (an epoch
    whose episodes are not a multiple of ``n_episodes_per_fit`` leaves a partial batch for the next),
    beside the environment, step counter and generators: a few kilobytes, no replay memory.

    Raises:
        ArloValueError: a key that is neither the block's nor an argument of its optimizer class
            (with the closest names), at construction or ``set_params()``.
    """

    capabilities = Capabilities(online=True, offline=False, discrete_actions=False)
    supported_regressor_types = ("generic_regressor",)
    stage_function = staticmethod(gpomdp_stage)
    model_path = "mushroom_rl.algorithms.policy_search.GPOMDP"

    def valid_param_names_for(self, new_params):
        """The defaults' names plus the keyword arguments of the optimizer class given (or the
        default one); None (any key) for a class that takes ``**kwargs``."""
        defaults = self.default_algo_params()
        optimizer = getattr(new_params.get("optimizer", defaults["optimizer"]), "current_actual_value", None)
        names = set(defaults)
        if isinstance(optimizer, type):
            try:
                sig = inspect.signature(optimizer)
            except (TypeError, ValueError):
                return None
            if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
                return None
            names |= {p.name for p in sig.parameters.values() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        return names

    def default_algo_params(self):
        return online_defaults(self.obj_name, {
            "policy": (Categorical, StateStdGaussianPolicy),
            "approximator": (Categorical, LinearApproximator),
            "optimizer": (Categorical, AdaptiveOptimizer),
            "eps": (Real, 1e-2, [1e-5, 1.0]),
            "std_0": (Real, 1.0, [1e-3, 100.0]),
        })
