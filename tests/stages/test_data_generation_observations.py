"""Data generation never broadcasts an observation that does not fit the observation space, and stores what
the environment returns when it fits."""

import numpy as np
import pytest

import stages
from arlo_dag import BaseEnvironment, Box, DataSetError, Discrete, Integer
from tests.helpers.toys import metric

# -- 3: an observation that does not fit the observation space is never broadcast --------------------------

class ScalarObsEnv(BaseEnvironment):
    """Declares a 2-d observation space; reset/step return ``obs_shape`` arrays."""

    def __init__(self, obj_name="scalar_obs", obs_shape=(1,), seeder=2, verbosity=0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.obs_shape = obs_shape
        self.observation_space = Box(low=-np.ones(2), high=np.ones(2))
        self.action_space = Discrete(2)
        self.gamma, self.horizon = 0.9, 5
        self._t = 0

    def _obs(self):
        return np.arange(1, 1 + int(np.prod(self.obs_shape)), dtype=float).reshape(self.obs_shape) + self._t

    def reset(self, state=None):
        self._t = 0
        return self._obs()

    def step(self, action):
        self._t += 1
        return self._obs(), 0.0, False, {}


def _generate(env):
    gen = stages.DataGenerationRandomUniformPolicy(metric(), "gen", verbosity=0, algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=6, obj_name="ns")})
    return gen.learn(env=env, store=False).train_data


def test_data_generation_refuses_observations_that_do_not_fit_the_space():
    with pytest.raises(DataSetError, match=r"'scalar_obs'.*shape \(1,\).*observation_space has shape \(2,\)"):
        _generate(ScalarObsEnv())


def test_data_generation_stores_what_the_env_returns_when_it_fits():
    data = _generate(ScalarObsEnv(obj_name="column_obs", obs_shape=(2, 1)))  # 2 values, as a column
    states = data.get_states()
    assert states.shape == (6, 2)
    np.testing.assert_array_equal(states[0], [1.0, 2.0])  # not [1, 1]: nothing broadcast
    np.testing.assert_array_equal(states[1], [2.0, 3.0])
