""":class:`GymEnvironment`: a gymnasium environment, or one written against the classic gym API, as a
:class:`~arlo_dag.units.env_base.BaseEnvironment`.

arlo_dag runs on gymnasium.  An environment class written for the classic ``gym`` package
(``class MyEnv(gym.Env)``, ``step`` returning ``(obs, reward, done, info)``, ``reset`` returning only
the observation, ``gym.spaces``) works when the user has ``gym`` installed, through the maintained
compatibility layer ``shimmy`` (its ``GymV21CompatibilityV0`` / ``GymV26CompatibilityV0`` wrappers;
``pip install 'arlo_dag[gym]'``).  Without ``gym``, :data:`GYM_HOW_TO` says what to install or how to
port (``import gymnasium as gym``).

Nothing here imports gymnasium, gym or shimmy before an environment is wrapped.
"""

import importlib
import inspect
import sys
from typing import Any

import numpy as np

from arlo_dag.core.errors import ArloTypeError, ArloValueError, DataSetError
from arlo_dag.units.env_base import BaseEnvironment

__all__ = ["GymEnvironment", "GYM_APIS", "GYM_HOW_TO", "is_gym_like", "classic_gym_api"]

#: The APIs :class:`GymEnvironment` reads: 'gymnasium' (``reset`` -> ``(obs, info)``, ``step`` ->
#: ``(obs, reward, terminated, truncated, info)``), 'gym-v21' (the classic API: ``reset`` -> ``obs``,
#: ``step`` -> ``(obs, reward, done, info)``), 'gym-v26' (gym 0.26, the gymnasium API on gym's classes);
#: 'auto' picks one from the environment.
GYM_APIS = ("auto", "gymnasium", "gym-v21", "gym-v26")

#: What to do when an environment needs the classic ``gym`` package and it is not installed.
GYM_HOW_TO = ("Either install gym and shimmy (the maintained compatibility layer arlo_dag runs classic gym "
              "environments through): pip install 'arlo_dag[gym]'; or port the environment to gymnasium: "
              "'import gymnasium as gym' instead of 'import gym', reset(seed=None, options=None) returning "
              "(observation, info) and step(action) returning (observation, reward, terminated, truncated, info) "
              "(see COMPATIBILITY.md, 'Environments written for gym').")


def _gym_module():
    """The classic ``gym`` package, or None when it is not installed (imported only when asked)."""
    try:
        return importlib.import_module("gym")
    except ImportError:
        return None


def _is_classic_gym_env(env):
    """True when ``env`` is an instance of the classic gym package's ``Env`` (gym is imported only when
    it already was: without it, no object can be one)."""
    gym = sys.modules.get("gym")
    return gym is not None and isinstance(env, getattr(gym, "Env", ()))


def _is_gymnasium_env(env):
    gymnasium = sys.modules.get("gymnasium")
    return gymnasium is not None and isinstance(env, gymnasium.Env)


def is_gym_like(env: Any) -> bool:
    """True when ``env`` is a gymnasium or a classic gym environment instance (what :func:`as_env_spec`
    wraps in a :class:`GymEnvironment`)."""
    return _is_gymnasium_env(env) or _is_classic_gym_env(env)


def classic_gym_api(env: Any) -> str:
    """'gym-v21' when ``env``'s ``reset`` takes no ``seed`` (the classic API), else 'gym-v26'."""
    try:
        params = inspect.signature(type(env).reset).parameters
    except (TypeError, ValueError):
        return "gym-v21"
    takes_seed = "seed" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())
    return "gym-v26" if takes_seed else "gym-v21"


def _shimmy_wrapper(api, owner):
    """shimmy's compatibility class for ``api`` ('gym-v21' or 'gym-v26').

    Raises:
        ArloValueError: gym or shimmy is not installed (the message says what to install or how to port).
    """
    if _gym_module() is None:
        raise ArloValueError(f"{owner}: api={api!r} needs the classic 'gym' package, which is not installed. "
                             + GYM_HOW_TO)
    try:
        compat = importlib.import_module("shimmy.openai_gym_compatibility")
    except ImportError as exc:
        raise ArloValueError(f"{owner}: a classic gym environment runs through shimmy's compatibility wrappers, "
                             "and shimmy is not installed: pip install 'arlo_dag[gym]' (or pip install shimmy).") \
            from exc
    return compat.GymV21CompatibilityV0 if api == "gym-v21" else compat.GymV26CompatibilityV0


def _mushroom_space(space, what, owner):
    """MushroomRL's Box / Discrete for a gymnasium Box / Discrete (shimmy converts gym's to these); a
    MushroomRL space is kept as it is."""
    from arlo_dag.units.dataset_io import from_gym_space

    if type(space).__module__.startswith("mushroom_rl"):
        return space
    try:
        return from_gym_space(space)
    except DataSetError as exc:
        raise ArloTypeError(f"{owner}: its {what} {space!r} has no MushroomRL form ({exc}); arlo_dag's blocks work "
                            "on Box and Discrete spaces.") from exc


class GymEnvironment(BaseEnvironment):
    """A gymnasium environment, or a classic gym one through shimmy, as a :class:`BaseEnvironment`.

    ``step(action)`` returns ``(observation, reward, absorbing, info)`` with ``absorbing`` gymnasium's
    ``terminated`` (as MushroomRL's own Gym wrapper: the episode's end by time is the ``horizon``;
    gymnasium's ``truncated`` is kept in ``info['truncated']``).  Discrete observations come out as
    ``numpy.array([s])``, a Discrete action ``numpy.array([a])`` goes in as the int ``a``.

    Args:
        obj_name (str): the environment's name.
        env: what to wrap: a ``gymnasium.Env`` or classic ``gym.Env`` instance; a class or callable
            returning one (called with ``env_kwargs``); or a registered id (``'CartPole-v1'``:
            ``gymnasium.make``, or ``gym.make`` through shimmy with ``api='gym-v21'`` / ``'gym-v26'``).
        env_kwargs (dict, None): keyword arguments of the class, callable or ``make``.
        gamma (float, 0.99): the discount factor (gym environments have none; MushroomRL's default).
        horizon (int, None): the episode length; None: the environment's ``spec.max_episode_steps``.
        api (str, 'auto'): one of :data:`GYM_APIS`.  'auto': a classic ``gym.Env`` is read as 'gym-v21'
            when its ``reset`` takes no ``seed`` (the classic API), else as 'gym-v26'; anything else as
            'gymnasium'.
        seeder (int, 2) and the other :class:`~arlo_dag.core.unit.AbstractUnit` arguments.

    Seeding (``seed()``, ``set_local_prng()``, done by every stage) seeds ``local_prng``, calls the
    wrapped environment's own ``set_local_prng(seed)`` when it has one (ARLO's convention), else its
    ``seed(seed)`` (the classic API), and passes the seed to its next ``reset`` (gymnasium's).

    Raises (at construction, before any work):
        ArloValueError: an unknown ``api``; ``api='gym-v21'`` / ``'gym-v26'`` (or a classic gym
            environment) while gym or shimmy is not installed (the message says what to install or
            how to port); a gymnasium environment written against the classic API (its ``reset``
            takes no ``seed``); no ``horizon`` and none in the environment's spec.
        ArloTypeError: ``env`` is not an environment, a callable or an id; a space other than Box or
            Discrete (or, for a classic gym environment, other than ``gym.spaces`` ones).
    """

    unhashed_members = BaseEnvironment.unhashed_members + ("_compat",)

    def __init__(self, obj_name: str, env: Any, env_kwargs: dict[str, Any] | None = None, gamma: float = 0.99,
                 horizon: float | None = None, api: str = "auto", seeder: int = 2,
                 log_mode: str = "console", checkpoint_log_path: str | None = None, verbosity: int = 3,
                 n_jobs: int = 1, job_type: str = "process") -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type)
        owner = f"GymEnvironment '{obj_name}'"
        if api not in GYM_APIS:
            raise ArloValueError(f"{owner}: 'api' must be one of {GYM_APIS}, got {api!r}.")
        if env_kwargs is not None and not isinstance(env_kwargs, dict):
            raise ArloTypeError(f"{owner}: 'env_kwargs' must be a dict or None, got {type(env_kwargs).__name__}.")
        self._compat = None
        self._pending_seed: int | None = None
        self.gym_env, self.api = self._make(env, dict(env_kwargs or {}), api, owner)
        try:
            compat = self._compat_env()
        except NotImplementedError as exc:  # shimmy converts gym.spaces only
            raise ArloTypeError(f"{owner}: shimmy cannot convert the spaces of {type(self.gym_env).__name__} ({exc}); "
                                "a classic gym environment declares gym.spaces.Box / gym.spaces.Discrete spaces (one "
                                "with MushroomRL's spaces, as ARLO's examples, is used from a BaseEnvironment "
                                "subclass that calls its step() and reset()).") from exc
        self.observation_space = _mushroom_space(compat.observation_space, "observation space", owner)
        self.action_space = _mushroom_space(compat.action_space, "action space", owner)
        self._discrete_obs = hasattr(self.observation_space, "n")
        self._discrete_act = hasattr(self.action_space, "n")
        if horizon is None:
            spec = getattr(compat, "spec", None) or getattr(self.gym_env, "spec", None)
            horizon = getattr(spec, "max_episode_steps", None)
        if horizon is None:
            raise ArloValueError(f"{owner}: give 'horizon' (the episode length): the environment's spec has no "
                                 "max_episode_steps.")
        if int(horizon) < 1 or not 0 < float(gamma) <= 1:
            raise ArloValueError(f"{owner}: 'horizon' must be >= 1 and 'gamma' in (0, 1], got {horizon!r}, {gamma!r}.")
        self.horizon, self.gamma = int(horizon), float(gamma)
        self.set_local_prng(self.seeder)

    # -- building ------------------------------------------------------------------------------------------
    @staticmethod
    def _make(env, env_kwargs, api, owner):
        """``(instance, api)`` of what ``env`` names (see the class's ``env`` argument)."""
        if isinstance(env, str):
            if api in ("gym-v21", "gym-v26"):
                gym = _gym_module()
                if gym is None:
                    raise ArloValueError(f"{owner}: api={api!r} needs the classic 'gym' package, which is not "
                                         "installed. " + GYM_HOW_TO)
                _shimmy_wrapper(api, owner)
                return gym.make(env, **env_kwargs), api
            import gymnasium

            return gymnasium.make(env, **env_kwargs), "gymnasium"
        if isinstance(env, type) or (callable(env) and not hasattr(env, "step")):
            env = env(**env_kwargs)
        elif env_kwargs:
            raise ArloValueError(f"{owner}: 'env_kwargs' is for a class, callable or id, not an environment instance.")
        if not (hasattr(env, "step") and hasattr(env, "reset")):
            raise ArloTypeError(f"{owner}: 'env' must be a gymnasium.Env or gym.Env (or a class, callable or id "
                                f"making one), got {type(env).__name__}. An environment with ARLO's interface "
                                "subclasses arlo_dag.BaseEnvironment instead.")
        if api == "auto":
            if _is_classic_gym_env(env):
                api = classic_gym_api(env)
            else:
                api = "gymnasium"
        if api == "gymnasium" and classic_gym_api(env) == "gym-v21":
            raise ArloValueError(f"{owner}: {type(env).__name__} is written against the classic gym API (its reset() "
                                 "takes no seed, and such a class returns only the observation from reset() and 4 "
                                 "values from step()), which gymnasium does not run. " + GYM_HOW_TO)
        if api in ("gym-v21", "gym-v26"):
            _shimmy_wrapper(api, owner)  # raises when gym or shimmy is missing
        return env, api

    def _compat_env(self):
        """The wrapped environment with gymnasium's API: itself, or shimmy's wrapper of a classic gym one
        (made on first use; never copied or pickled: see ``__getstate__``)."""
        if self._compat is None:
            if self.api == "gymnasium":
                self._compat = self.gym_env
            else:
                self._compat = _shimmy_wrapper(self.api, f"GymEnvironment '{self.obj_name}'")(env=self.gym_env)
        return self._compat

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_compat"] = None  # shimmy's wrapper forwards every attribute: rebuilt from gym_env instead
        return state

    def snapshot_identity(self) -> Any:
        """The members of this wrapper and of the wrapped environment (numpy generators by their state)."""
        from arlo_dag.units.env_recording import generator_state

        ident = super().snapshot_identity()
        inner = {k: generator_state(v) for k, v in vars(self.gym_env).items()} if hasattr(self.gym_env, "__dict__") \
            else {}
        ident["gym_env"] = {"class": type(self.gym_env), "state": inner}
        return ident

    # -- dynamics ------------------------------------------------------------------------------------------
    def _action(self, action):
        if self._discrete_act:
            return int(np.ravel(action)[0])
        return np.asarray(action, dtype=float).reshape(self.action_space.shape)

    def _observation(self, obs):
        if self._discrete_obs:
            return np.array([int(np.ravel(obs)[0])])
        return np.asarray(obs, dtype=float).reshape(self.observation_space.shape)

    def step(self, action: Any) -> tuple[Any, float, bool, dict[str, Any]]:
        """One step: ``(observation, reward, absorbing, info)`` (``info['truncated']`` gymnasium's flag).

        Raises:
            ArloValueError: the environment's ``step`` does not return gymnasium's 5 values (a classic
                environment read as 'gymnasium').
        """
        out = self._compat_env().step(self._action(action))
        if not isinstance(out, tuple) or len(out) != 5:
            raise ArloValueError(f"GymEnvironment '{self.obj_name}': {type(self.gym_env).__name__}.step() returned "
                                 f"{len(out) if isinstance(out, tuple) else type(out).__name__} values, not "
                                 "gymnasium's 5 (obs, reward, terminated, truncated, info). " + GYM_HOW_TO)
        obs, reward, terminated, truncated, info = out
        info = dict(info or {})
        info["truncated"] = bool(truncated)
        return self._observation(obs), float(reward), bool(terminated), info

    def reset(self, state: Any = None) -> Any:
        """Reset the wrapped environment (with the pending seed, see the class) and return the observation.

        Raises:
            ArloValueError: a ``state``: a gym environment cannot be reset to a given state.
        """
        if state is not None:
            raise ArloValueError(f"GymEnvironment '{self.obj_name}': a gym environment cannot be reset to a given "
                                 "state (reset(state=None) only).")
        seed, self._pending_seed = self._pending_seed, None
        out = self._compat_env().reset(seed=seed)
        if not (isinstance(out, tuple) and len(out) == 2 and isinstance(out[1], dict)):
            raise ArloValueError(f"GymEnvironment '{self.obj_name}': {type(self.gym_env).__name__}.reset() did not "
                                 "return gymnasium's (observation, info). " + GYM_HOW_TO)
        return self._observation(out[0])

    def render(self, mode: str = "human") -> Any:
        return self._compat_env().render()

    def close(self) -> None:
        self._compat_env().close()

    # -- seeding -------------------------------------------------------------------------------------------
    def set_local_prng(self, new_seeder: int) -> None:
        """Seed ``local_prng`` and the wrapped environment (see the class)."""
        super().set_local_prng(new_seeder)
        if "gym_env" not in self.__dict__:  # not built yet
            return
        seed = int(new_seeder)
        if hasattr(self.gym_env, "set_local_prng"):
            self.gym_env.set_local_prng(seed)
        elif self.api == "gym-v21" and callable(getattr(self.gym_env, "seed", None)):
            self.gym_env.seed(seed)
        space: Any = getattr(self._compat_env(), "action_space", None)
        if hasattr(space, "seed"):
            space.seed(seed)
        self._pending_seed = None if self.api == "gym-v21" else seed
