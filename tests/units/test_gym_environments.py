"""GymEnvironment: gymnasium environments, and environments written against the classic gym API
(``gym.Env``, 4-tuple ``step``, ``reset`` returning only the observation, ``gym.spaces``) through
shimmy when gym is installed; the error without gym says what to install or how to port."""

import sys

import numpy as np
import pytest

from arlo_dag import ArloTypeError, ArloValueError, GymEnvironment
from arlo_dag.units import as_env_spec, build_env
from arlo_dag.units.env_gym import GYM_HOW_TO, classic_gym_api


def _classic_chain_class(gym):
    class ClassicChain(gym.Env):
        """A chain of ``n`` states, written against the classic gym API (as gym 0.21's docs show)."""

        def __init__(self, n=5):
            self.observation_space = gym.spaces.Box(low=np.zeros(1), high=np.full(1, float(n)), dtype=np.float64)
            self.action_space = gym.spaces.Discrete(2)
            self.n, self.s = n, 0
            self.rng = np.random.default_rng(0)

        def set_local_prng(self, seed):  # ARLO's convention, called when the environment is seeded
            self.rng = np.random.default_rng(seed)

        def reset(self):
            self.s = int(self.rng.integers(0, self.n - 1))
            return np.array([self.s], dtype=float)

        def step(self, action):
            self.s = min(self.n - 1, max(0, self.s + (1 if action == 1 else -1)))
            done = self.s == self.n - 1
            return np.array([self.s], dtype=float), float(done), done, {}

    return ClassicChain


def test_classic_gym_environment_runs_through_shimmy():
    gym = pytest.importorskip("gym")
    pytest.importorskip("shimmy")
    chain = _classic_chain_class(gym)
    env = GymEnvironment("chain", env=chain(), gamma=0.9, horizon=20, verbosity=0)
    assert env.api == "gym-v21" and classic_gym_api(chain()) == "gym-v21"
    assert env.action_space.n == 2 and env.observation_space.shape == (1,)
    first = build_env(env.to_spec(), seed=3)
    obs = first.reset()
    out = first.step(np.array([1]))  # a MushroomRL Discrete action
    assert obs.shape == (1,) and len(out) == 4 and out[3]["truncated"] is False
    again = build_env(env.to_spec(), seed=3)  # seeded through the environment's own set_local_prng
    assert np.array_equal(again.reset(), obs)


def test_gymnasium_environment_by_id_takes_its_horizon_from_the_spec():
    env = GymEnvironment("cartpole", env="CartPole-v1", verbosity=0)
    assert env.api == "gymnasium" and env.horizon == 500 and env.observation_space.shape == (4,)
    a, b = build_env(env.to_spec(), seed=1), build_env(env.to_spec(), seed=1)
    assert np.array_equal(a.reset(), b.reset())  # the seed reaches gymnasium's reset
    assert as_env_spec(env).fingerprint() == as_env_spec(GymEnvironment("other", env="CartPole-v1",
                                                                        verbosity=0)).fingerprint()


def test_gymnasium_class_written_against_the_classic_api_is_refused_with_the_way_out():
    import gymnasium

    class HalfPorted(gymnasium.Env):  # 'import gymnasium as gym' alone, the classic methods kept
        observation_space = gymnasium.spaces.Discrete(3)
        action_space = gymnasium.spaces.Discrete(2)

        def reset(self):
            return 0

        def step(self, action):
            return 0, 0.0, False, {}

    with pytest.raises(ArloValueError, match=r"classic gym API.*pip install 'arlo_dag\[gym\]'.*import gymnasium as gym"):
        GymEnvironment("half", env=HalfPorted(), horizon=5)


def test_without_gym_the_error_says_what_to_install_or_how_to_port(monkeypatch):
    monkeypatch.setitem(sys.modules, "gym", None)  # as if gym were not installed
    with pytest.raises(ArloValueError, match=r"gym.*not installed.*pip install 'arlo_dag\[gym\]'"):
        GymEnvironment("cp", env="CartPole-v1", api="gym-v26")
    assert "import gymnasium as gym" in GYM_HOW_TO


def test_a_gym_environment_passed_as_env_says_how_to_wrap_it():
    import gymnasium

    with pytest.raises(ArloTypeError, match=r"GymEnvironment\(obj_name, env="):
        as_env_spec(gymnasium.make("CartPole-v1"))


def test_bad_arguments_are_named():
    with pytest.raises(ArloValueError, match="'api' must be one of"):
        GymEnvironment("x", env="CartPole-v1", api="gym")
    with pytest.raises(ArloTypeError, match="must be a gymnasium.Env or gym.Env"):
        GymEnvironment("x", env=object(), horizon=5)
