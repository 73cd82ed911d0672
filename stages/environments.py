"""Environments of the reference (§20): MushroomRL's classic ones and the LQG.

Each is a :class:`arlo_dag.BaseEnvironment`, so it records its constructor arguments and travels as
an :class:`arlo_dag.EnvSpec`.
"""

import numpy as np
import scipy.linalg
from mushroom_rl.environments import CarOnHill

from arlo_dag import BaseEnvironment, Box
from arlo_dag.errors import ArloValueError

__all__ = ["BaseCarOnHill", "LQG"]


class BaseCarOnHill(BaseEnvironment, CarOnHill):
    """MushroomRL's CarOnHill (§20.7): 2-d Box observations, 2 discrete actions.

    Args:
        obj_name (str), horizon (int, 100), gamma (float, 0.95), and the AbstractUnit arguments.
    """

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", horizon=100, gamma=0.95):
        BaseEnvironment.__init__(self, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                                 checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                                 job_type=job_type)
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


def _as_matrix(value, name):
    arr = np.atleast_2d(np.asarray(value, dtype=float))
    if not np.all(np.isfinite(arr)):
        raise ArloValueError(f"LQG: '{name}' must be finite.")
    return arr


class LQG(BaseEnvironment):
    """A Linear-Quadratic Gaussian control problem (§20.10), after potion's ``lq.py``.

    ``s' = clip(A s + B a + w, -max_pos, max_pos)`` with ``w ~ N(0, env_noise)``, ``a`` clipped to
    ``[-max_action, max_action]``, reward ``-(s'Qs + a'Ra)`` on the current state.  The initial state
    is uniform in ``[-max_pos, max_pos]``.  With ``is_eval_phase`` True, ``N(0, controller_noise)``
    is added to each action before it reaches the dynamics.

    Args:
        obj_name (str); A, B, Q, R (arrays, ``np.eye(1)``); max_pos (float, 1.0); max_action (float, 1.0);
        env_noise, controller_noise (covariance arrays, ``np.eye(1)``); horizon (int, 10);
        gamma (float, 0.9); and the AbstractUnit arguments.

    Raises:
        ArloValueError: on shapes that do not fit together or non-positive bounds.
    """

    def __init__(self, obj_name, A=np.eye(1), B=np.eye(1), Q=np.eye(1), R=np.eye(1), max_pos=1.0, max_action=1.0,
                 env_noise=np.eye(1), controller_noise=np.eye(1), horizon=10, gamma=0.9, seeder=2,
                 log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type)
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
        if max_pos <= 0 or max_action <= 0:
            raise ArloValueError(f"LQG '{obj_name}': 'max_pos' and 'max_action' must be > 0.")
        self.max_pos, self.max_action = float(max_pos), float(max_action)
        self.ds, self.du = ds, du
        self.horizon, self.gamma = int(horizon), float(gamma)
        self.observation_space = Box(low=-self.max_pos * np.ones(ds), high=self.max_pos * np.ones(ds))
        self.action_space = Box(low=-self.max_action * np.ones(du), high=self.max_action * np.ones(du))
        self.is_eval_phase = False
        self._state = np.zeros(ds)

    def step(self, action):
        u = np.clip(np.ravel(np.atleast_1d(action)).astype(float), -self.max_action, self.max_action)
        if self.is_eval_phase:
            u = u + self.local_prng.multivariate_normal(np.zeros(self.du), self.controller_noise)
        noise = self.local_prng.multivariate_normal(np.zeros(self.ds), self.env_noise)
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
