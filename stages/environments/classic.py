"""Environments of the reference: MushroomRL's classic ones and the LQG.

Each is a :class:`arlo_dag.BaseEnvironment`: ``learn()`` takes a snapshot of it (an
:class:`arlo_dag.EnvSpec` holding a deep copy, fingerprinted by its state), so members changed in place
(``env.gamma = 0.5``, ``lqg.env_noise[:] *= 0.01``) reach both the cache key and the run.  Array
arguments are copied on construction: no two environments share an array, defaults included.
"""

import numpy as np
import scipy.linalg
from mushroom_rl.environments import CarOnHill, CartPole, GridWorld, InvertedPendulum
from mushroom_rl.utils.angles import normalize_angle
from scipy.integrate import odeint

from arlo_dag import BaseEnvironment, Box
from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.session import current_session
from arlo_dag.core.unit import unit_args_from

__all__ = ["BaseGridWorld", "BaseCarOnHill", "BaseCartPole", "BaseInvertedPendulum", "LQG"]


def _check_mdp(cls_name, obj_name, gamma, horizon):
    """Refuse a horizon that is not an int >= 1 or a gamma outside (0, 1], before MushroomRL sees them."""
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ArloValueError(f"{cls_name} '{obj_name}': 'horizon' must be an int >= 1, got {horizon!r}.")
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.integer, np.floating)) or not 0 < gamma <= 1:
        raise ArloValueError(f"{cls_name} '{obj_name}': 'gamma' must be a number in (0, 1], got {gamma!r}.")


class _MushroomEnvironment(BaseEnvironment):
    """Shared parts of the MushroomRL-backed environments: spaces, gamma, horizon and dt mirrored
    from MushroomRL's ``MDPInfo``; ``seed()`` reseeds ``local_prng`` (never numpy's global generator)."""

    def _mirror_mdp_info(self):
        mdp = self._mdp_info
        self.observation_space, self.action_space = mdp.observation_space, mdp.action_space
        self.gamma, self.horizon, self._dt = mdp.gamma, mdp.horizon, mdp.dt

    def seed(self, seed=None):
        BaseEnvironment.seed(self, seed)

    def stop(self):
        viewer = getattr(self, "_viewer", None)
        if viewer is not None and getattr(viewer, "_screen", None) is not None:
            viewer.close()


def _check_cell(name, cell, height, width, obj_name):
    try:
        r, c = (int(v) for v in cell)
    except (TypeError, ValueError):
        raise ArloTypeError(f"BaseGridWorld '{obj_name}': '{name}' must be a (row, column) pair, got {cell!r}.") from None
    if not (0 <= r < height and 0 <= c < width):
        raise ArloValueError(f"BaseGridWorld '{obj_name}': '{name}' {tuple(cell)} is outside the {height}x{width} grid.")
    return r, c


class BaseGridWorld(_MushroomEnvironment, GridWorld):
    """MushroomRL's GridWorld: Discrete(height*width) observations, 4 discrete actions
    (up, down, left, right); reward 10 and absorbing at ``goal``, else 0; gamma 0.9, horizon 100.

    Args:
        height (int), width (int): the grid's size (>= 1 each, at least 2 cells).
        goal (tuple): (row, column) of the goal.
        obj_name (str), and the AbstractUnit arguments.
        start (tuple, (0, 0)): (row, column) of the start.

    Raises:
        ArloValueError / ArloTypeError: a non-positive size, a goal or start off the grid, or start == goal.
    """

    def __init__(self, height, width, goal, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None,
                 verbosity=3, n_jobs=1, job_type="process", start=(0, 0)):
        for name, v in (("height", height), ("width", width)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ArloValueError(f"BaseGridWorld '{obj_name}': '{name}' must be an int >= 1, got {v!r}.")
        goal = _check_cell("goal", goal, height, width, obj_name)
        start = _check_cell("start", start, height, width, obj_name)
        if goal == start:
            raise ArloValueError(f"BaseGridWorld '{obj_name}': 'start' and 'goal' are the same cell {goal}.")
        BaseEnvironment.__init__(self, **unit_args_from(locals()))
        GridWorld.__init__(self, height=int(height), width=int(width), goal=goal, start=start)
        self._mirror_mdp_info()

    def step(self, action):
        return GridWorld.step(self, np.asarray(action, dtype=int).reshape(-1))

    def reset(self, state=None):
        if state is not None:
            state = np.asarray(state, dtype=int).reshape(-1)
        return GridWorld.reset(self, state)

    def render(self, mode="human"):
        return GridWorld.render(self)


class BaseCarOnHill(BaseEnvironment, CarOnHill):
    """MushroomRL's CarOnHill: 2-d Box observations, 2 discrete actions.

    Args:
        obj_name (str), horizon (int, 100), gamma (float, 0.95), and the AbstractUnit arguments.
    """

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", horizon=100, gamma=0.95):
        _check_mdp("BaseCarOnHill", obj_name, gamma, horizon)
        BaseEnvironment.__init__(self, **unit_args_from(locals()))
        CarOnHill.__init__(self, horizon=horizon, gamma=gamma)
        self.observation_space = self._mdp_info.observation_space
        self.action_space = self._mdp_info.action_space
        self.gamma = gamma
        self.horizon = horizon

    def step(self, action):
        return CarOnHill.step(self, np.asarray(action, dtype=int).reshape(-1))

    def reset(self, state=None):
        return CarOnHill.reset(self, state)

    def render(self, mode="human"):
        return CarOnHill.render(self)

    def stop(self):
        viewer = getattr(self, "_viewer", None)
        if viewer is not None and getattr(viewer, "_screen", None) is not None:
            viewer.close()

    def seed(self, seed=None):
        BaseEnvironment.seed(self, seed)


class BaseCartPole(_MushroomEnvironment, CartPole):
    """MushroomRL's CartPole: state (angle, angular velocity), 3 discrete actions
    (-max_u, 0, +max_u) plus uniform noise in [-noise_u, noise_u]; reward -1 and absorbing when the
    pole falls past 90 degrees.  The initial angle and the noise are drawn from ``local_prng``.

    Args:
        obj_name (str), the AbstractUnit arguments, m (float, 2), M (float, 8), l (float, 0.5),
        g (float, 9.8), mu (float, 1e-2), max_u (float, 50), noise_u (float, 10),
        horizon (int, 3000), gamma (float, 0.95).
    """

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", m=2, M=8, l=0.5, g=9.8, mu=1e-2, max_u=50, noise_u=10, horizon=3000,
                 gamma=0.95):
        _check_mdp("BaseCartPole", obj_name, gamma, horizon)
        BaseEnvironment.__init__(self, **unit_args_from(locals()))
        CartPole.__init__(self, m=m, M=M, l=l, g=g, mu=mu, max_u=max_u, noise_u=noise_u, horizon=horizon,
                          gamma=gamma)
        self._mirror_mdp_info()

    def reset(self, state=None):
        if state is None:
            self._state = np.array([self.local_prng.uniform(-np.pi / 8.0, np.pi / 8.0), 0.0])
        else:
            self._state = np.array(state, dtype=float).reshape(2)
            self._state[0] = normalize_angle(self._state[0])
        self._last_u = 0
        return self._state.copy()

    def step(self, action):
        a = int(np.asarray(action).reshape(-1)[0])
        u = -self._max_u if a == 0 else (0.0 if a == 1 else self._max_u)
        self._last_u = u
        u += self.local_prng.uniform(-self._noise_u, self._noise_u)
        new_state = odeint(self._dynamics, self._state, [0, self._dt], (u,))
        self._state = np.array(new_state[-1])
        self._state[0] = normalize_angle(self._state[0])
        if np.abs(self._state[0]) > np.pi * 0.5:
            return self._state.copy(), -1.0, True, {}
        return self._state.copy(), 0.0, False, {}

    def render(self, mode="human"):
        return CartPole.render(self)


class BaseInvertedPendulum(_MushroomEnvironment, InvertedPendulum):
    """MushroomRL's InvertedPendulum: state (angle, angular velocity), one Box action
    (torque in [-max_u, max_u]), reward cos(angle), dt 0.01.

    Args:
        obj_name (str), the AbstractUnit arguments, m (float, 1), l (float, 1), g (float, 9.8),
        mu (float, 1e-2), max_u (float, 5), horizon (int, 5000), gamma (float, 0.99),
        random_start (bool, False): MushroomRL's option, start at a uniform angle (drawn from
        ``local_prng``) instead of pi/2.
    """

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", m=1, l=1, g=9.8, mu=1e-2, max_u=5, horizon=5000, gamma=0.99,
                 random_start=False):
        _check_mdp("BaseInvertedPendulum", obj_name, gamma, horizon)
        BaseEnvironment.__init__(self, **unit_args_from(locals()))
        InvertedPendulum.__init__(self, random_start=random_start, m=m, l=l, g=g, mu=mu, max_u=max_u,
                                  horizon=horizon, gamma=gamma)
        self._mirror_mdp_info()

    def reset(self, state=None):
        if state is None:
            angle = self.local_prng.uniform(-np.pi, np.pi) if self._random else np.pi / 2
            self._state = np.array([angle, 0.0])
            self._last_u = 0.0
            return self._state.copy()
        return InvertedPendulum.reset(self, np.array(state, dtype=float).reshape(2)).copy()

    def step(self, action):
        state, reward, absorbing, info = InvertedPendulum.step(self, np.asarray(action, dtype=float).reshape(-1))
        return state.copy(), float(reward), absorbing, info

    def render(self, mode="human"):
        return InvertedPendulum.render(self)


_FACTORS = current_session().memo("stages.environments.factors")  # a memo: never part of a cache key


def _covariance_factor(cov):
    """A matrix L with L @ L.T == cov (cached by content; works for singular covariances too)."""
    key = (cov.shape, cov.tobytes())
    factor = _FACTORS.get(key)
    if factor is None:
        vals, vecs = np.linalg.eigh(cov)
        factor = vecs * np.sqrt(np.clip(vals, 0.0, None))
        if len(_FACTORS) > 256:
            _FACTORS.clear()
        _FACTORS[key] = factor
    return factor


def _gaussian(rng, cov):
    """One draw of N(0, cov): a standard normal vector through the cached factor of ``cov``
    (``multivariate_normal`` recomputes an SVD on every call, which dominated LQG's step time)."""
    return _covariance_factor(cov) @ rng.standard_normal(cov.shape[0])


def _as_matrix(value, name):
    """A private float copy of ``value`` as a 2-d array (never the caller's or a default's array)."""
    arr = np.atleast_2d(np.array(value, dtype=float, copy=True))
    if not np.all(np.isfinite(arr)):
        raise ArloValueError(f"LQG: '{name}' must be finite.")
    return arr


def _check_cost_matrix(mat, name, obj_name):
    """Raise ArloValueError unless the cost matrix ``mat`` is symmetric and positive definite.

    Symmetric: ``|M - M'| <= 1e-8 * max(1, |M|)`` entry-wise; positive definite: its smallest eigenvalue
    is above ``1e-12 * max(1, |largest eigenvalue|)`` (a positive semi-definite matrix is refused: the
    cost must be negative for every non-zero state and action).
    """
    scale = max(1.0, float(np.max(np.abs(mat))))
    asym = float(np.max(np.abs(mat - mat.T)))
    if asym > 1e-8 * scale:
        raise ArloValueError(f"LQG '{obj_name}': '{name}' must be a symmetric matrix (the reward is -(s'Qs + a'Ra)); "
                             f"got {mat.tolist()}, which differs from its transpose by up to {asym:.3g}.")
    eig = np.linalg.eigvalsh(mat)
    if eig.min() <= 1e-12 * max(1.0, float(np.max(np.abs(eig)))):
        raise ArloValueError(f"LQG '{obj_name}': '{name}' must be positive definite (every eigenvalue > 0, so that "
                             f"every reward is negative); got {mat.tolist()}, whose smallest eigenvalue is "
                             f"{eig.min():.3g}.")


class LQG(BaseEnvironment):
    """A Linear-Quadratic Gaussian control problem, after potion's ``lq.py``.

    ``s' = clip(A s + B a + w, -max_pos, max_pos)`` with ``w ~ N(0, env_noise)``, ``a`` clipped to
    ``[-max_action, max_action]``, reward ``-(s'Qs + a'Ra)`` on the current state.  The initial state
    is uniform in ``[-max_pos, max_pos]``.  With ``is_eval_phase`` True, ``N(0, controller_noise)``
    is added to each action before it reaches the dynamics.

    Args:
        obj_name (str); A, B, Q, R (arrays, ``np.eye(1)``); max_pos (float, 1.0); max_action (float, 1.0);
        env_noise, controller_noise (covariance arrays, ``np.eye(1)``); horizon (int, 10);
        gamma (float, 0.9); and the AbstractUnit arguments.
        env_noise_is_scale (bool, False): beyond the reference: True reads ``env_noise`` as ARLO's code does,
            as a matrix scaling a standard normal (``w = env_noise @ N(0, I)``), to reproduce ARLO's numbers.

    Raises (at construction, before any work):
        ArloValueError: on shapes that do not fit together, non-positive bounds, or a ``Q`` or ``R``
            that is not symmetric positive definite (e.g. ``Q=-np.eye(2)``).
    """

    def __init__(self, obj_name, A=np.eye(1), B=np.eye(1), Q=np.eye(1), R=np.eye(1), max_pos=1.0, max_action=1.0,
                 env_noise=np.eye(1), controller_noise=np.eye(1), horizon=10, gamma=0.9, seeder=2,
                 log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process",
                 env_noise_is_scale=False):
        _check_mdp("LQG", obj_name, gamma, horizon)
        super().__init__(**unit_args_from(locals()))
        self.A, self.B = _as_matrix(A, "A"), _as_matrix(B, "B")
        self.Q, self.R = _as_matrix(Q, "Q"), _as_matrix(R, "R")
        self.env_noise = _as_matrix(env_noise, "env_noise")
        self.controller_noise = _as_matrix(controller_noise, "controller_noise")
        ds, du = self.B.shape
        checks = {"A": (self.A, (ds, ds)), "Q": (self.Q, (ds, ds)), "R": (self.R, (du, du)),
                  "env_noise": (self.env_noise, (ds, ds)), "controller_noise": (self.controller_noise, (du, du))}
        for name, (mat, shape) in checks.items():
            if mat.shape != shape:
                raise ArloValueError(f"LQG '{obj_name}': '{name}' has shape {mat.shape}, expected {shape} "
                                     f"(B is {self.B.shape}).")
        _check_cost_matrix(self.Q, "Q", obj_name)
        _check_cost_matrix(self.R, "R", obj_name)
        if max_pos <= 0 or max_action <= 0:
            raise ArloValueError(f"LQG '{obj_name}': 'max_pos' and 'max_action' must be > 0.")
        self.max_pos, self.max_action = float(max_pos), float(max_action)
        self.ds, self.du = ds, du
        self.horizon, self.gamma = int(horizon), float(gamma)
        self.observation_space = Box(low=-self.max_pos * np.ones(ds), high=self.max_pos * np.ones(ds))
        self.action_space = Box(low=-self.max_action * np.ones(du), high=self.max_action * np.ones(du))
        self.is_eval_phase = False
        self.env_noise_is_scale = bool(env_noise_is_scale)
        self._state = np.zeros(ds)

    def step(self, action):
        u = np.clip(np.ravel(np.atleast_1d(action)).astype(float), -self.max_action, self.max_action)
        if self.is_eval_phase:
            u = u + _gaussian(self.local_prng, self.controller_noise)
        if self.env_noise_is_scale:  # ARLO's code: env_noise scales a standard normal (w ~ N(0, env_noise env_noise'))
            noise = self.env_noise @ self.local_prng.standard_normal(self.ds)
        else:
            noise = _gaussian(self.local_prng, self.env_noise)
        s = self._state
        cost = float(s @ self.Q @ s + u @ self.R @ u)
        self._state = np.clip(self.A @ s + self.B @ u + noise, -self.max_pos, self.max_pos)
        return self._state.copy(), -cost, False, {}

    def reset(self, state=None):
        if state is None:
            self._state = self.local_prng.uniform(-self.max_pos, self.max_pos, size=self.ds)
        else:
            self._state = np.asarray(state, dtype=float).reshape(self.ds)
        return self._state.copy()

    def get_optimal_K(self):
        """The optimal gain of the discounted problem: the policy is ``a = K s`` (K returned as -K*).

        Solves the discrete algebraic Riccati equation (scipy) for ``sqrt(gamma) A``, ``sqrt(gamma) B``,
        which is the discounted LQR.
        """
        g = np.sqrt(self.gamma)
        P = scipy.linalg.solve_discrete_are(g * self.A, g * self.B, self.Q, self.R)
        K = np.linalg.solve(self.R + self.gamma * self.B.T @ P @ self.B, self.gamma * self.B.T @ P @ self.A)
        return -K
