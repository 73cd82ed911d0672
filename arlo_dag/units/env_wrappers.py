"""The base wrappers: :class:`BaseWrapper` delegates to the wrapped environment;
:class:`BaseObservationWrapper`, :class:`BaseActionWrapper` and :class:`BaseRewardWrapper` change one
part of a step."""

from abc import abstractmethod
from typing import Any

from arlo_dag.core.errors import ArloTypeError
from arlo_dag.units.env_base import BaseEnvironment

__all__ = ["BaseWrapper", "BaseObservationWrapper", "BaseActionWrapper", "BaseRewardWrapper"]


class BaseWrapper(BaseEnvironment):
    """Base of wrappers: delegates everything to ``env``.

    A wrapper travels as a recipe: ``spec.wrapped(MyWrapper, **fitted_state)`` is the spec of
    ``MyWrapper(env=spec.build(seed), **fitted_state)``; its fitted state (arrays, fitted
    scikit-learn transformers, ...) is part of the spec, its fingerprint and its pickle.

    Args:
        env (BaseEnvironment): the environment to wrap.
        obj_name (str, None): default ``'<env.obj_name>_<WrapperClass>'``.
        seeder (int, 2), and the other :class:`AbstractUnit` arguments by keyword (``**unit_args``;
            their defaults are recorded in the wrapper's recipe as if spelt out).

    Raises:
        ArloTypeError: ``env`` is not a BaseEnvironment.
    """

    def __init__(self, env: Any, obj_name: str | None = None, seeder: int = 2, **unit_args: Any) -> None:
        if not isinstance(env, BaseEnvironment):
            raise ArloTypeError(f"Wrapper '{obj_name or type(self).__name__}': 'env' must be a BaseEnvironment, got "
                                f"{type(env).__name__}.")
        if obj_name is None:
            obj_name = f"{env.obj_name}_{type(self).__name__}"
        super().__init__(obj_name=obj_name, seeder=seeder, **unit_args)
        self.env = env
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.gamma = env.gamma
        self.horizon = env.horizon

    def unwrapped(self) -> BaseEnvironment:
        return self.env.unwrapped()

    def _info_dt(self):
        return self.env._info_dt()

    def stop(self) -> None:
        return self.env.stop()

    def step(self, action: Any) -> tuple[Any, float, bool, dict[str, Any]]:
        return self.env.step(action)

    def reset(self, state: Any = None) -> Any:
        return self.env.reset(state)

    def render(self, mode: str = "human") -> Any:
        return self.env.render(mode)

    def close(self) -> Any:
        return self.env.close()

    def seed(self, seed: int | None = None) -> Any:
        super().seed(seed)
        return self.env.seed(seed)

    def set_local_prng(self, new_seeder: int) -> None:
        super().set_local_prng(new_seeder)
        self.env.set_local_prng(new_seeder)


class BaseObservationWrapper(BaseWrapper):
    """Wrap observations: implement :meth:`observation` and set ``observation_space``."""

    def reset(self, state: Any = None) -> Any:
        return self.observation(self.env.reset(state))

    def step(self, action: Any) -> tuple[Any, float, bool, dict[str, Any]]:
        observation, reward, absorbing, info = self.env.step(action)
        return self.observation(observation), reward, absorbing, info

    @abstractmethod
    def observation(self, observation: Any) -> Any:
        """Return the transformed observation."""


class BaseActionWrapper(BaseWrapper):
    """Wrap actions: implement :meth:`action` and set ``action_space``."""

    def step(self, action: Any) -> tuple[Any, float, bool, dict[str, Any]]:
        return self.env.step(self.action(action))

    @abstractmethod
    def action(self, action: Any) -> Any:
        """Return the action the wrapped environment receives."""


class BaseRewardWrapper(BaseWrapper):
    """Wrap rewards: implement :meth:`reward`."""

    def step(self, action: Any) -> tuple[Any, float, bool, dict[str, Any]]:
        observation, reward, absorbing, info = self.env.step(action)
        return observation, self.reward(reward), absorbing, info

    @abstractmethod
    def reward(self, reward: float) -> float:
        """Return the transformed reward."""
