"""The :class:`EnvSpec`: how an environment travels between stages, processes and Dask workers.

A spec is one of two forms (see :mod:`arlo_dag.units.environment` for the whole picture):

- a **snapshot** (``EnvSpec.snapshot(env)``): a private deep copy of the environment as it is now,
  fingerprinted by the content hash of its class and state;
- a **recipe** (``EnvSpec(factory, kwargs, params)``): a factory plus its keyword arguments (values
  that are EnvSpecs are built first, which is how wrappers nest) plus members set after
  construction, fingerprinted by those.

:class:`AbstractEnvironment` is what a spec builds and snapshots: the interface that
:class:`~arlo_dag.units.env_base.BaseEnvironment` implements (this module does not import it).
"""

import copy
import sys
from abc import ABCMeta, abstractmethod
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.identity.hashing import Unhashable, hash_value
from arlo_dag.units.env_recording import record_init_kwargs

__all__ = ["AbstractEnvironment", "EnvSpec", "as_env_spec", "build_env", "env_info"]


class AbstractEnvironment(metaclass=ABCMeta):
    """The interface of an environment, as an :class:`EnvSpec` uses it: ``step``, ``reset``, ``seed``,
    ``set_local_prng``, ``set_params``, ``get_params``, ``info``, ``obj_name`` and
    :meth:`snapshot_identity`.  Subclass :class:`~arlo_dag.BaseEnvironment`, which implements it."""

    if TYPE_CHECKING:  # what BaseEnvironment and AbstractUnit give every environment (nothing at run time)
        obj_name: str

        @property
        def info(self) -> Any: ...

        def seed(self, seed: int | None = None) -> None: ...

        def set_local_prng(self, new_seeder: int) -> None: ...

    @abstractmethod
    def step(self, action: Any) -> Any:
        """Apply ``action``; return ``(observation, reward, absorbing, info)``."""

    @abstractmethod
    def reset(self, state: Any = None) -> Any:
        """Reset to ``state`` (or a fresh initial state) and return the observation."""

    @abstractmethod
    def snapshot_identity(self) -> Any:
        """Plain values that determine this environment's behaviour now (hashed into a snapshot's fingerprint)."""


_UNHASHED_ENV_KWARGS = ("verbosity", "log_mode", "checkpoint_log_path", "obj_name")

# What a BaseEnvironment has that an EnvSpec deliberately does not: an EnvSpec is immutable.
_ENV_ONLY = ("step", "reset", "render", "close", "stop", "seed", "set_params", "set_local_prng", "unwrapped",
             "sample_from_box_action_space", "sample_from_box_observation_space", "local_prng", "env", "to_spec",
             "recipe_spec", "snapshot_identity", "save", "update_verbosity", "unit_args", "unhashed_members")


class EnvSpec:
    """A picklable, hashable, immutable description of an environment: a snapshot or a recipe.

    Args:
        factory (type): the environment class (a :class:`BaseEnvironment` subclass) or a callable.
        kwargs (dict, None): its keyword arguments; values that are EnvSpecs are built first
            (this is how wrappers nest).
        params (dict, None): members set with ``set_params()`` after construction.

    For a :class:`BaseEnvironment` subclass the constructor's defaults are filled into ``kwargs``,
    so ``EnvSpec(Cls, {...})`` and ``Cls(...).recipe_spec()`` have the same fingerprint.
    ``EnvSpec.snapshot(env)`` makes the other kind, a snapshot of an environment instance.

    Read-only members, as an environment has them: ``observation_space``, ``action_space``,
    ``gamma``, ``horizon``, ``info`` (MushroomRL's ``MDPInfo``, computed once per spec) and
    ``get_params(names)``.  A spec cannot be stepped: ``build(seed)`` gives an environment that can.

    Raises:
        ArloTypeError: ``factory`` is not callable.
    """

    __slots__ = ("factory", "kwargs", "params", "_snapshot", "_fingerprint", "_mdp")

    def __init__(self, factory: Callable[..., Any], kwargs: dict[str, Any] | None = None,
                 params: dict[str, Any] | None = None) -> None:
        if not callable(factory):
            raise ArloTypeError(f"EnvSpec: 'factory' must be callable, got {factory!r}.")
        self.factory = factory
        self.kwargs = dict(kwargs or {})
        if isinstance(factory, type) and issubclass(factory, AbstractEnvironment):
            full = record_init_kwargs(factory, (), self.kwargs, uncopied=(AbstractEnvironment, EnvSpec))
            if full is not None:
                self.kwargs = full
        self.params = dict(params or {})
        self._snapshot = None
        self._fingerprint: Any = None  # the digest once computed, or the Unhashable to raise again
        self._mdp = None

    @classmethod
    def snapshot(cls, env: Any) -> "EnvSpec":
        """The spec of ``env`` as it is now: it keeps a private deep copy (``copy.deepcopy(env)``), and
        builds by deep-copying that copy, so later changes to ``env`` (or to a built environment) never
        reach it.  Its fingerprint hashes the copy's class and :meth:`BaseEnvironment.snapshot_identity`.

        Raises:
            ArloTypeError: ``env`` is not a BaseEnvironment.
            ArloValueError: ``env`` cannot be deep-copied (give its class ``__deepcopy__`` or
                ``__reduce_ex__``, as :class:`stages.environments.mujoco.BaseMujoco` does).
        """
        if not isinstance(env, AbstractEnvironment):
            raise ArloTypeError(f"EnvSpec.snapshot: expected a BaseEnvironment, got {type(env).__name__}.")
        try:
            private = copy.deepcopy(env)
        except Exception as exc:  # noqa: BLE001 - reported with the environment's name
            raise ArloValueError(f"Environment '{env.obj_name}' ({type(env).__name__}) cannot be snapshotted: "
                                 f"copy.deepcopy failed ({type(exc).__name__}: {exc}). Define __deepcopy__ or "
                                 "__reduce_ex__ on its class to rebuild the members that cannot be copied.") from exc
        return cls._of_snapshot(private, {})

    @classmethod
    def _of_snapshot(cls, private, params):
        spec = object.__new__(cls)
        spec.factory, spec.kwargs, spec.params = type(private), {}, dict(params)
        spec._snapshot, spec._fingerprint, spec._mdp = private, None, None
        return spec

    @property
    def is_snapshot(self) -> bool:
        """True for a snapshot of an instance, False for a recipe."""
        return self._snapshot is not None

    # -- building -------------------------------------------------------------------------------------
    def build(self, seed: int | None = None) -> Any:
        """A fresh environment; with ``seed``, reseeded (``seed()`` then ``set_local_prng()``)."""
        if self._snapshot is not None:
            env = copy.deepcopy(self._snapshot)
        else:
            kwargs = {k: (v.build(seed) if isinstance(v, EnvSpec) else copy.deepcopy(v))
                      for k, v in self.kwargs.items()}
            env = self.factory(**kwargs)
        if self.params:
            env.set_params(copy.deepcopy(self.params))
        if seed is not None:
            env.seed(int(seed))
            env.set_local_prng(int(seed))
        return env

    def with_params(self, **params: Any) -> "EnvSpec":
        """A new spec whose built environment also has these members set."""
        if self._snapshot is not None:
            return EnvSpec._of_snapshot(self._snapshot, {**self.params, **params})
        return EnvSpec(self.factory, self.kwargs, {**self.params, **params})

    def wrapped(self, wrapper_cls: type, **wrapper_kwargs: Any) -> "EnvSpec":
        """A new (recipe) spec for ``wrapper_cls(env=<this env>, **wrapper_kwargs)``."""
        return EnvSpec(wrapper_cls, {"env": self, **wrapper_kwargs})

    @property
    def inner(self) -> "EnvSpec | None":
        """The spec of the wrapped environment, or None for an unwrapped one."""
        if self._snapshot is not None:
            inner = getattr(self._snapshot, "env", None)  # a wrapper's environment
            return EnvSpec.snapshot(inner) if isinstance(inner, AbstractEnvironment) else None
        return self.kwargs.get("env") if isinstance(self.kwargs.get("env"), EnvSpec) else None

    # -- what a script reads from an environment ------------------------------------------------------
    def mdp_info(self) -> Any:
        """MushroomRL's ``MDPInfo`` (spaces, gamma, horizon) of the environment this spec builds.

        Computed once per spec (a snapshot without params reads its copy; otherwise the
        environment is built once): a spec never changes, so neither does its MDP information.
        """
        if self._mdp is None:
            if self._snapshot is not None and not self.params:
                self._mdp = self._snapshot.info
            else:
                self._mdp = self.build().info
        return self._mdp

    @property
    def info(self) -> Any:
        """MushroomRL's ``MDPInfo`` of the environment (as ``BaseEnvironment.info``)."""
        return self.mdp_info()

    @property
    def observation_space(self) -> Any:
        return self.mdp_info().observation_space

    @property
    def action_space(self) -> Any:
        return self.mdp_info().action_space

    @property
    def gamma(self) -> float:
        return self.mdp_info().gamma

    @property
    def horizon(self) -> float:
        return self.mdp_info().horizon

    def get_params(self, params_names: Iterable[str]) -> dict[str, Any]:
        """The values of the named members of the environment this spec builds (copies).

        Raises:
            ArloValueError: on a name that is not a member of the environment.
        """
        env = self._snapshot if self._snapshot is not None and not self.params else self.build()
        return env.get_params(params_names)

    def __getattr__(self, name: str) -> Any:
        # only called for names the class does not define: explain the ones an environment has
        if not name.startswith("_") and (name in _ENV_ONLY or hasattr(AbstractEnvironment, name)):
            raise AttributeError(f"'EnvSpec' object has no attribute {name!r}: an EnvSpec is an immutable "
                                 f"snapshot or recipe of an environment; call spec.build(seed) (or "
                                 f"arlo_dag.build_env(spec, seed)) for an environment to use.")
        raise AttributeError(f"'EnvSpec' object has no attribute {name!r}")

    # -- identity -------------------------------------------------------------------------------------
    def fingerprint(self) -> str:
        """A stable sha256 hex digest of what this spec builds.

        A snapshot: the environment's class and :meth:`BaseEnvironment.snapshot_identity`, plus the
        params; a recipe: the factory, its arguments (logging-only ones left out) and the params.

        Raises:
            Unhashable: part of the environment's state has no stable content hash (the stages
                that use it then run uncached).
        """
        if self._fingerprint is None:
            try:
                if self._snapshot is not None:
                    self._fingerprint = hash_value({"snapshot": self._snapshot, "params": self.params})
                else:
                    kwargs = {k: v for k, v in self.kwargs.items() if k not in _UNHASHED_ENV_KWARGS}
                    self._fingerprint = hash_value({"factory": self.factory, "kwargs": kwargs, "params": self.params})
            except Unhashable as exc:
                self._fingerprint = Unhashable(self._unhashable_reason(exc))
        if isinstance(self._fingerprint, Exception):
            raise self._fingerprint
        return self._fingerprint

    def _unhashable_reason(self, exc) -> str:
        """Why the fingerprint failed, naming the environment and the first member that cannot be hashed."""
        if self._snapshot is not None:
            env, parts = self._snapshot, {**self._snapshot.snapshot_identity(), **self.params}
            where = f"environment '{env.obj_name}' ({type(env).__name__})"
        else:
            env, parts = None, {**self.kwargs, **self.params}
            where = f"environment recipe {getattr(self.factory, '__qualname__', repr(self.factory))}"
        for name, value in parts.items():
            try:
                hash_value(value)
            except Unhashable as inner:
                return f"{where}: member '{name}' cannot be hashed ({inner})"
        return f"{where}: {exc}"

    def __arlo_hash__(self) -> Any:
        return self.fingerprint()

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if not isinstance(other, EnvSpec):
            return False
        try:
            return self.fingerprint() == other.fingerprint()
        except Unhashable:
            return False

    def __hash__(self) -> int:
        try:
            return hash(self.fingerprint())
        except Unhashable:
            return id(self)

    def __getstate__(self) -> dict[str, Any]:
        return {"factory": self.factory, "kwargs": self.kwargs, "params": self.params, "snapshot": self._snapshot}

    def __setstate__(self, state: Any) -> None:
        self.factory, self.kwargs, self.params = state["factory"], state["kwargs"], state["params"]
        self._snapshot = state.get("snapshot")
        self._fingerprint = None
        self._mdp = None

    def __repr__(self) -> str:
        name = getattr(self.factory, "__qualname__", repr(self.factory))
        params = f", params={self.params!r}" if self.params else ""
        if self._snapshot is not None:
            return f"EnvSpec(snapshot of {name} '{self._snapshot.obj_name}'{params})"
        shown = {k: v for k, v in self.kwargs.items() if k not in _UNHASHED_ENV_KWARGS}
        return f"EnvSpec({name}, {shown}{params})"


def as_env_spec(env: Any, what: str = "env") -> "EnvSpec | None":
    """The EnvSpec of a BaseEnvironment (a snapshot of it as it is now) or an EnvSpec (itself);
    None stays None.

    Raises:
        ArloTypeError: for anything else.
    """
    if env is None or isinstance(env, EnvSpec):
        return env
    if isinstance(env, AbstractEnvironment):
        return EnvSpec.snapshot(env)
    if _is_gym_env(env):
        raise ArloTypeError(f"'{what}' must be a BaseEnvironment or an EnvSpec, got the gym environment "
                            f"{type(env).__name__}: wrap it, arlo_dag.GymEnvironment(obj_name, env=..., gamma=..., "
                            "horizon=...) (a classic gym one runs through shimmy: pip install 'arlo_dag[gym]').")
    raise ArloTypeError(f"'{what}' must be a BaseEnvironment or an EnvSpec, got {type(env).__name__}.")


def _is_gym_env(env):
    """Whether ``env`` is a gymnasium or classic gym environment (neither package is imported here)."""
    return any(mod is not None and isinstance(env, getattr(mod, "Env", ()))
               for mod in (sys.modules.get("gymnasium"), sys.modules.get("gym")))


def env_info(env: Any) -> Any:
    """The ``MDPInfo`` of an EnvSpec (built once, then remembered) or of a BaseEnvironment."""
    if isinstance(env, EnvSpec):
        return env.mdp_info()
    if isinstance(env, AbstractEnvironment):
        return env.info
    raise ArloTypeError(f"'env' must be a BaseEnvironment or an EnvSpec, got {type(env).__name__}.")


def build_env(env: Any, seed: int | None = None) -> Any:
    """An environment instance from an EnvSpec (built fresh) or a BaseEnvironment (deep-copied)."""
    if isinstance(env, EnvSpec):
        return env.build(seed)
    if isinstance(env, AbstractEnvironment):
        new = copy.deepcopy(env)
        if seed is not None:
            new.seed(int(seed))
            new.set_local_prng(int(seed))
        return new
    raise ArloTypeError(f"'env' must be a BaseEnvironment or an EnvSpec, got {type(env).__name__}.")
