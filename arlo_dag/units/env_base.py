"""The :class:`BaseEnvironment`: the base of every environment, and how it is snapshotted."""

import copy
from abc import abstractmethod
from collections.abc import Iterable
from typing import Any

import numpy as np

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.spaces import sample_box
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.units.env_recording import generator_state, record_init_kwargs
from arlo_dag.units.env_spec import AbstractEnvironment, EnvSpec

__all__ = ["BaseEnvironment"]


class BaseEnvironment(AbstractUnit, AbstractEnvironment):
    """Base of every environment; subclass it for your own.

    A subclass sets ``observation_space`` and ``action_space`` (MushroomRL ``Box`` / ``Discrete``),
    ``gamma`` and ``horizon``, and implements ``step(action)`` returning ``(observation, reward,
    absorbing, info)`` and ``reset(state=None)`` returning the observation.  Every source of
    randomness must use ``self.local_prng``; ``seed()`` calls ``set_local_prng()``.
    Discrete actions arrive as ``numpy.array([a])``.  It is abstract (``ABCMeta``): a subclass
    without ``step`` or ``reset`` cannot be instantiated.

    **Snapshots and identity.**  ``learn()`` takes a snapshot of the environment it is given
    (:meth:`EnvSpec.snapshot`): a ``copy.deepcopy`` of it as it is then, which every stage builds
    from, and whose fingerprint (part of every cache key) is the content hash of the class and of
    :meth:`snapshot_identity` — by default every member in ``__dict__`` except those named in
    :attr:`unhashed_members`.  So a member changed in place after construction changes both the key
    and the run.  An environment whose members cannot be deep-copied or hashed (C objects, as in
    MuJoCo) declares how instead:

    - copying: ``__deepcopy__`` / ``__reduce_ex__`` (Python's own protocol) rebuilding those members,
      e.g. from the constructor's arguments (:meth:`recipe_spec`), then restoring the Python members;
    - identity: override :meth:`snapshot_identity` to return plain values that determine them
      (``stages.environments.mujoco.BaseMujoco`` does both).

    A member that cannot be hashed and is not declared makes the fingerprint raise
    :class:`~arlo_dag.identity.hashing.Unhashable`: the stages then run uncached, never on a guessed key.

    The constructor's keyword arguments (defaults included, copied) are recorded when the object is
    created, so :meth:`recipe_spec` needs no code in a subclass, MushroomRL multiple inheritance
    included (``class MyEnv(BaseEnvironment, SomeMushroomEnv)``).
    """

    #: Members carried into every copy but left out of the fingerprint: logging-only settings, the
    #: constructor record (the state itself is hashed) and caches.  Extend it in a subclass with
    #: ``unhashed_members = BaseEnvironment.unhashed_members + ("my_cache",)``.
    unhashed_members: tuple[str, ...] = ("logger", "verbosity", "log_mode", "checkpoint_log_path", "obj_name",
    "_init_kwargs",
                        "_param_overrides", "_box_sampling")

    #: Set by a subclass (None until then): MushroomRL ``Box`` / ``Discrete`` spaces, the discount and the horizon.
    observation_space: Any
    action_space: Any
    gamma: float
    horizon: float
    _init_kwargs: Any  # the constructor's keyword arguments, a dict (None: it took *args)
    _param_overrides: dict[str, Any]  # the members set with set_params

    def __new__(cls, *args: Any, **kwargs: Any) -> "BaseEnvironment":
        obj = super().__new__(cls)
        obj._init_kwargs = record_init_kwargs(cls, args, kwargs, uncopied=(AbstractEnvironment, EnvSpec))
        obj._param_overrides = {}
        return obj

    def __init__(self, obj_name: str, seeder: int = 2, log_mode: str = "console",
                 checkpoint_log_path: str | None = None, verbosity: int = 3, n_jobs: int = 1,
                 job_type: str = "process") -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        for member in ("observation_space", "action_space", "gamma", "horizon"):
            if not hasattr(self, member):
                setattr(self, member, None)

    # -- snapshot and recipe ---------------------------------------------------------------------------
    def to_spec(self) -> EnvSpec:
        """The :class:`EnvSpec` of this environment as it is now: a snapshot (see :meth:`EnvSpec.snapshot`)."""
        return EnvSpec.snapshot(self)

    def snapshot_identity(self) -> Any:
        """What identifies this environment's behaviour now; hashed, with the class, into the
        fingerprint of its snapshot.

        Default: ``__dict__`` without :attr:`unhashed_members`, numpy generators by their
        bit-generator state.  Override it when a member holds an object the hasher cannot read (a C
        object): return plain values (numbers, strings, arrays, dicts, lists) that determine it.
        """
        skip = set(type(self).unhashed_members)
        return {k: generator_state(v) for k, v in self.__dict__.items() if k not in skip}

    def __arlo_hash__(self) -> dict[str, Any]:
        return {"class": type(self), "state": self.snapshot_identity()}

    def recipe_spec(self) -> EnvSpec:
        """The recipe :class:`EnvSpec` of the constructor's arguments and the members set with
        ``set_params``.  Changes made to members in place are not in it: use :meth:`to_spec`.

        Raises:
            ArloTypeError: when the constructor's arguments could not be recorded (``*args``).
        """
        if getattr(self, "_init_kwargs", None) is None:
            raise ArloTypeError(f"Environment '{self.obj_name}' ({type(self).__name__}) cannot be turned into an "
                                "EnvSpec: its constructor takes *args. Use keyword arguments.")
        kwargs = {k: (v.recipe_spec() if isinstance(v, BaseEnvironment) else copy.deepcopy(v))
                  for k, v in self._init_kwargs.items()}
        return EnvSpec(type(self), kwargs, copy.deepcopy(self._param_overrides))

    # -- MushroomRL interface --------------------------------------------------------------------------
    @abstractmethod
    def step(self, action: Any) -> tuple[Any, float, bool, dict[str, Any]]:
        """Apply ``action``; return ``(observation, reward, absorbing, info)``."""

    @abstractmethod
    def reset(self, state: Any = None) -> Any:
        """Reset to ``state`` (or a fresh initial state) and return the observation."""

    def render(self, mode: str = "human") -> None:
        pass

    def close(self) -> None:
        pass

    def seed(self, seed: int | None = None) -> None:
        """Reseed: calls :meth:`set_local_prng` (every source of randomness uses ``local_prng``)."""
        if seed is not None:
            self.set_local_prng(seed)

    def stop(self) -> None:
        pass

    def unwrapped(self) -> "BaseEnvironment":
        return self

    @property
    def info(self) -> Any:
        """MushroomRL's ``MDPInfo``: observation space, action space, gamma, horizon."""
        if self.observation_space is None or self.action_space is None:
            raise ArloValueError(f"Environment '{self.obj_name}' has no observation or action space set.")
        mdp = getattr(self, "_mdp_info", None)  # MushroomRL environments keep theirs (with their dt)
        if (mdp is not None and mdp.observation_space is self.observation_space
                and mdp.action_space is self.action_space and mdp.gamma == self.gamma
                and mdp.horizon == self.horizon):
            return mdp
        from mushroom_rl.core import MDPInfo  # mushroom_rl.core imports torch: only when asked

        return MDPInfo(self.observation_space, self.action_space, self.gamma, self.horizon, self._info_dt())

    def _info_dt(self):
        """The control time step reported in :attr:`info` (MushroomRL's, else ``self.dt``, else 0.1)."""
        mdp = getattr(self, "_mdp_info", None)
        if mdp is not None:
            return mdp.dt
        return getattr(self, "dt", 0.1)

    # -- sampling ----------------------------------------------------------------------------------------
    def _sample_from_box(self, space):
        """One sample inside a Box from ``local_prng`` (see :func:`arlo_dag.core.spaces.sample_box`)."""
        cache = self.__dict__.setdefault("_box_sampling", {})  # id(space) -> (space, low, high, all bounded)
        return sample_box(space, self.local_prng, cache, owner=f"Environment '{self.obj_name}'")

    def sample_from_box_action_space(self) -> np.ndarray:
        return self._sample_from_box(self.action_space)

    def sample_from_box_observation_space(self) -> np.ndarray:
        return self._sample_from_box(self.observation_space)

    # -- parameters ---------------------------------------------------------------------------------------
    def set_params(self, params_dict: dict[str, Any]) -> None:
        """Set members by name (recorded, so the environment's :meth:`recipe_spec` rebuilds them).

        Raises:
            ArloValueError: on a name that is not a member of this environment.
        """
        for name, value in params_dict.items():
            if not hasattr(self, name):
                raise ArloValueError(f"Environment '{self.obj_name}' has no member '{name}'.")
            setattr(self, name, value)
            self._param_overrides[name] = value

    def get_params(self, params_names: Iterable[str]) -> dict[str, Any]:
        """The current values of the named members.

        Raises:
            ArloValueError: on a name that is not a member of this environment.
        """
        missing = [n for n in params_names if not hasattr(self, n)]
        if missing:
            raise ArloValueError(f"Environment '{self.obj_name}' has no member(s) {missing}.")
        return {n: copy.deepcopy(getattr(self, n)) for n in params_names}
