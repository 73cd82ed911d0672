"""Metrics that evaluate a policy from a fixed grid of starting states.

:class:`GridStartsDiscountedReward` is the evaluation of Ernst, Geurts and Wehenkel (2005),
"Tree-Based Batch Mode Reinforcement Learning", for CarOnHill, as MushroomRL's own CarOnHill FQI
example runs it: one episode from each of the 17 x 17 = 289 states ``(0.125 i, 0.375 j)``,
``i, j = -8 .. 8`` (position in [-1, 1], velocity in [-3, 3]), the discounted return of each, and
their mean.  Other grids (other environments, other resolutions) are arguments.

All episodes are stepped in lock-step: one ``predict`` on every running episode's state per step
(an extra-trees ``predict`` costs about the same on one state as on 289).
"""

import numpy as np

from arlo_dag import ArloTypeError, ArloValueError, BlockOutput, Metric, StageError
from arlo_dag.blocks import batch_actions
from arlo_dag.blocks.metrics import step_together
from arlo_dag.core.seeding import spawn_seeds
from arlo_dag.units import as_env_spec, build_env

__all__ = ["GridStartsDiscountedReward", "grid_of_states"]


def _as_vector(value, name, owner):
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ArloTypeError(f"{owner}: '{name}' must be a sequence of numbers, got {value!r}.") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ArloValueError(f"{owner}: '{name}' must hold at least one finite number, got {value!r}.")
    return arr


def _as_counts(value, size, owner):
    values = [value] * size if isinstance(value, (int, np.integer)) and not isinstance(value, bool) else value
    try:
        values = list(values)
    except TypeError:
        raise ArloTypeError(f"{owner}: 'n_points' must be an int or a sequence of ints, got {value!r}.") from None
    if len(values) != size:
        raise ArloValueError(f"{owner}: 'n_points' has {len(values)} entries but 'low'/'high' have {size}.")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ArloValueError(f"{owner}: every entry of 'n_points' must be an int >= 1, got {value!r}.")
    return tuple(int(v) for v in values)


def grid_of_states(low, high, n_points):
    """The regular grid of states spanned by ``low``, ``high`` and ``n_points``, one row per state.

    Dimension ``k`` takes ``n_points[k]`` evenly spaced values from ``low[k]`` to ``high[k]`` (both
    included; a single point sits at ``low[k]``).  Rows are in C order: the first dimension varies
    slowest (MushroomRL's CarOnHill example: position outer, velocity inner).

    Args:
        low, high (sequences of floats): the corners of the grid (same length, ``low <= high``).
        n_points (sequence of ints): points per dimension (each >= 1).

    Returns:
        np.ndarray: shape ``(prod(n_points), len(low))``.
    """
    axes = [np.linspace(lo, hi, n) if n > 1 else np.array([lo]) for lo, hi, n in zip(low, high, n_points)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


class GridStartsDiscountedReward(Metric):
    """The mean discounted return of a policy over episodes started from a grid of states.  Higher is better.

    The defaults are the 289 starting states of Ernst et al. (2005) for CarOnHill
    (``stages.BaseCarOnHill``): position in [-1, 1] and velocity in [-3, 3], 17 points each.  Each
    episode starts with ``env.reset(state)`` (the environment must accept a state: MushroomRL's
    CarOnHill does; wrappers pass it to the environment they wrap) and runs until it is absorbed or
    reaches the environment's horizon; its return is ``sum_t gamma^t r_t`` (MushroomRL's
    ``compute_J``).  ``eval_mean`` is the mean over the grid, ``eval_var`` the variance,
    ``single_episode_evals`` the return of each start in :meth:`starting_states` order.

    Args:
        obj_name (str): name of the metric.
        low (sequence of floats, (-1, -3)), high (sequence of floats, (1, 3)): the grid's corners, in
            the coordinates of the (unwrapped) environment's state.
        n_points (int or sequence of ints, 17): points per dimension.
        seeder (int, 2): seeds the tie-breaking of greedy actions and the environment of each start.
        the other :class:`arlo_dag.AbstractUnit` arguments (``log_mode``, ``checkpoint_log_path``,
            ``verbosity``, ``n_jobs``, ``job_type``) by keyword, passed on as ``**unit_args``.

    A policy with an approximator is evaluated in batch (one ``predict`` per step on every running
    episode's state, greedy or the approximator's output, as ``DiscountedReward(batch=True)``);
    a policy without one is asked ``draw_action`` state by state, still in lock-step.

    Raises:
        ArloTypeError: ``low``/``high`` not sequences of numbers, ``n_points`` not ints.
        ArloValueError: ``low`` and ``high`` of different lengths, non-finite, ``low > high``
            somewhere, or ``n_points`` entries < 1 or of the wrong count.
    """

    requires_env = True

    def __init__(self, obj_name, low=(-1.0, -3.0), high=(1.0, 3.0), n_points=17, seeder=2, **unit_args):
        owner = f"GridStartsDiscountedReward '{obj_name}'"
        low, high = _as_vector(low, "low", owner), _as_vector(high, "high", owner)
        if low.size != high.size:
            raise ArloValueError(f"{owner}: 'low' has {low.size} entries and 'high' {high.size}; they must match.")
        if np.any(low > high):
            raise ArloValueError(f"{owner}: 'low' must be <= 'high' in every dimension, got low={low.tolist()}, "
                                 f"high={high.tolist()}.")
        counts = _as_counts(n_points, low.size, owner)
        super().__init__(obj_name=obj_name, seeder=seeder, **unit_args)
        self.low, self.high, self.n_points = low, high, counts

    def config(self):
        return {"low": self.low.tolist(), "high": self.high.tolist(), "n_points": list(self.n_points)}

    @property
    def n_starts(self):
        """The number of starting states (``prod(n_points)``: 289 by default)."""
        return int(np.prod(self.n_points))

    def starting_states(self):
        """The starting states, one row each (see :func:`grid_of_states`)."""
        return grid_of_states(self.low, self.high, self.n_points)

    # -- evaluation ---------------------------------------------------------------------------------------
    def evaluate(self, block_res, block=None, train_data=None, env=None):
        """Evaluate the policy in ``block_res`` from every starting state on ``env`` (default ``block_res.env``).

        Returns:
            float: the mean discounted return over the grid; ``eval_var`` and ``single_episode_evals`` are set.

        Raises:
            ArloTypeError: ``block_res`` is not a BlockOutput with a policy.
            ArloValueError: no environment, or its state has another dimension than the grid.
            StageError: a return is NaN or inf.
        """
        owner = f"GridStartsDiscountedReward '{self.obj_name}'"
        if not isinstance(block_res, BlockOutput) or block_res.policy is None:
            raise ArloTypeError(f"{owner}: 'block_res' must be a BlockOutput with a policy.")
        env = env if env is not None else block_res.env
        if env is None:
            raise ArloValueError(f"{owner} needs an environment.")
        returns = self.start_returns(block_res.policy, as_env_spec(env))
        self.single_episode_evals = returns.tolist()
        self.eval_mean = float(np.mean(returns))
        self.eval_var = float(np.var(returns))
        return self.eval_mean

    def start_returns(self, policy, env):
        """The discounted return of the episode from each starting state (an array of ``n_starts``).

        Args:
            policy (BasePolicy): the policy (batch mode when it has an approximator).
            env (EnvSpec or BaseEnvironment): the environment.
        """
        owner = f"GridStartsDiscountedReward '{self.obj_name}'"
        starts = self.starting_states()
        envs = [build_env(env, s) for s in spawn_seeds(self.seeder, len(starts))]
        state_shape = getattr(envs[0].unwrapped().observation_space, "shape", None)
        if state_shape is None or int(np.prod(state_shape)) != starts.shape[1]:
            raise ArloValueError(f"{owner}: the grid has {starts.shape[1]} dimensions but the environment "
                                 f"'{getattr(envs[0], 'obj_name', envs[0])}' has states of shape {state_shape}.")
        states = [np.asarray(e.reset(start.copy()), dtype=float) for e, start in zip(envs, starts)]
        gamma, horizon = float(envs[0].gamma), int(envs[0].horizon)
        n = len(envs)
        returns, discount, active = np.zeros(n), np.ones(n), np.ones(n, dtype=bool)
        rng = np.random.default_rng(self.seeder)
        batch = getattr(policy, "approximator", None) is not None
        if not batch:
            np.random.seed(self.seeder % 2**32)  # MushroomRL policies draw from numpy's global generator

        def act(idx):
            if batch:
                return batch_actions(policy, np.stack([states[i].ravel() for i in idx]), rng)
            return [policy.draw_action(states[i]) for i in idx]

        step_together(envs, states, act, gamma, horizon, returns, discount, active, dtype=float)
        if not np.all(np.isfinite(returns)):
            raise StageError(f"{owner}: an episode's return is NaN or inf (the policy or the environment produced "
                             "non-finite values).")
        return returns
