"""Small pieces several test modules build the same way: the batch DiscountedReward most block tests score with,
a CarOnHill whose episodes start anywhere, and a toy time series for the time-series metric."""

import numpy as np

from arlo_dag import BaseEnvironment, Box, DiscountedReward, Discrete
from stages import BaseCarOnHill


def metric(n=3):
    """A quiet batch DiscountedReward over ``n`` episodes."""
    return DiscountedReward(obj_name="dr", n_episodes=n, batch=True, verbosity=0)


class RandomStartCarOnHill(BaseCarOnHill):
    """CarOnHill whose episodes start anywhere (so random data sees the goal)."""

    def reset(self, state=None):
        if state is None:
            state = np.array([self.local_prng.uniform(-1, 1), self.local_prng.uniform(-3, 3)])
        return BaseCarOnHill.reset(self, state)


class SeriesEnv(BaseEnvironment):
    """A toy time series: observe the phase of a sine wave (``period`` steps a turn), guess whether it rises (+1)
    or not (-1), with the two members the time-series metric asks for.

    ``reset()`` starts at an integer time step in ``[min_time_step..., max_time_step... - horizon]``
    and records every start it used in ``starts`` (class-level, for the test).
    """

    starts = []

    def __init__(self, obj_name, horizon=5, gamma=0.9, seeder=2, verbosity=0, max_time_step=10000, period=12.0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.horizon, self.gamma, self.period = horizon, gamma, period
        self.observation_space = Box(low=-np.ones(2), high=np.ones(2))
        self.action_space = Discrete(2)
        self.min_time_step_for_time_series_evaluation = 0
        self.max_time_step_for_time_series_evaluation = max_time_step
        self._t = 0

    def _phase(self, t):
        return 2 * np.pi * t / self.period

    def _obs(self):
        return np.array([np.sin(self._phase(self._t)), np.cos(self._phase(self._t))])

    def reset(self, state=None):
        lo = int(self.min_time_step_for_time_series_evaluation)
        hi = max(lo, int(self.max_time_step_for_time_series_evaluation) - self.horizon)
        self._t = int(self.local_prng.integers(lo, hi + 1))
        SeriesEnv.starts.append((lo, hi + self.horizon, self._t))
        return self._obs()

    def step(self, action):
        rises = np.sin(self._phase(self._t + 1)) > np.sin(self._phase(self._t))
        reward = 1.0 if (int(np.ravel(action)[0]) == 1) == rises else -1.0
        self._t += 1
        return self._obs(), reward, False, {}
