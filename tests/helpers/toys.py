"""Small pieces several test modules build the same way: the batch DiscountedReward most block tests score with,
a hyper-parameter named after itself, an FQI-family block on small extra trees, a CarOnHill whose episodes start
anywhere, and a toy time series for the time-series metric."""

import numpy as np
from sklearn.ensemble import ExtraTreesRegressor

from arlo_dag import BaseEnvironment, Box, Categorical, DiscountedReward, Discrete, Integer
from stages import BaseCarOnHill


def metric(n=3):
    """A quiet batch DiscountedReward over ``n`` episodes."""
    return DiscountedReward(obj_name="dr", n_episodes=n, batch=True, verbosity=0)


def hp(cls, name, value, **kw):
    """A hyper-parameter of class ``cls`` whose hp_name and obj_name are both ``name``."""
    return cls(hp_name=name, current_actual_value=value, obj_name=name, **kw)


def on_extra_trees(block, n_iterations, n_estimators, approximator=ExtraTreesRegressor):
    """``block`` (an FQI-family block) with its own policy kept and ``n_iterations`` fits of ``approximator``:
    ``n_estimators`` trees, at least 2 samples a leaf, random_state 0."""
    params = block.get_params()
    block.set_params({"policy": params["policy"], "approximator": hp(Categorical, "approximator", approximator),
                      "n_iterations": hp(Integer, "n_iterations", n_iterations),
                      "n_estimators": hp(Integer, "n_estimators", n_estimators),
                      "min_samples_leaf": hp(Integer, "min_samples_leaf", 2),
                      "random_state": hp(Integer, "random_state", 0)})
    return block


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
