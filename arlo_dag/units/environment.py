"""Environments (§20): :class:`EnvSpec`, :class:`BaseEnvironment` and the base wrappers.

An environment travels between stages, processes and Dask workers as an :class:`EnvSpec`, in one of
two forms:

- a **snapshot** (``EnvSpec.snapshot(env)``, ``env.to_spec()``, what every ``learn()`` makes of the
  environment it is given): a private deep copy of the environment *as it is at that moment* —
  members changed in place after construction (``env.gamma = 0.5``, ``env.env_noise[:] *= 0.01``)
  included.  ``build(seed)`` deep-copies it again, so the snapshot never changes; its fingerprint is
  the content hash of the environment's class and state (:meth:`BaseEnvironment.snapshot_identity`).
- a **recipe** (``EnvSpec(factory, kwargs, params)``, ``spec.wrapped(Wrapper, **fitted_state)``,
  ``env.recipe_spec()``): a factory plus its keyword arguments (values that are EnvSpecs are built
  first, which is how wrappers nest) plus members set after construction; its fingerprint hashes
  the factory, the arguments and the members.

``spec.build(seed)`` makes a fresh, seeded environment anywhere.  A spec also answers what an ARLO
script reads from an environment (``observation_space``, ``action_space``, ``gamma``, ``horizon``,
``info``, ``get_params``); to step one, build it.
"""

import copy
import inspect
from abc import ABCMeta, abstractmethod

import numpy as np
from mushroom_rl.core import MDPInfo
from mushroom_rl.utils.spaces import Box, Discrete

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.identity.code_identity import MemoDict
from arlo_dag.identity.hashing import Unhashable, hash_value

__all__ = ["EnvSpec", "BaseEnvironment", "BaseWrapper", "BaseObservationWrapper", "BaseActionWrapper",
           "BaseRewardWrapper", "as_env_spec", "build_env", "env_info"]

# Constructor arguments that change only logging: left out of an EnvSpec's identity.
_UNHASHED_ENV_KWARGS = ("verbosity", "log_mode", "checkpoint_log_path", "obj_name")

# What a BaseEnvironment has that an EnvSpec deliberately does not: an EnvSpec is immutable.
_ENV_ONLY = ("step", "reset", "render", "close", "stop", "seed", "set_params", "set_local_prng", "unwrapped",
             "sample_from_box_action_space", "sample_from_box_observation_space", "local_prng", "env")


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

    Read-only members, as an environment has them (§18.1): ``observation_space``, ``action_space``,
    ``gamma``, ``horizon``, ``info`` (MushroomRL's ``MDPInfo``, computed once per spec) and
    ``get_params(names)``.  A spec cannot be stepped: ``build(seed)`` gives an environment that can.

    Raises:
        ArloTypeError: ``factory`` is not callable.
    """

    __slots__ = ("factory", "kwargs", "params", "_snapshot", "_fingerprint", "_mdp")

    def __init__(self, factory, kwargs=None, params=None):
        if not callable(factory):
            raise ArloTypeError(f"EnvSpec: 'factory' must be callable, got {factory!r}.")
        self.factory = factory
        self.kwargs = dict(kwargs or {})
        if isinstance(factory, type) and issubclass(factory, BaseEnvironment):
            full = _record_init_kwargs(factory, (), self.kwargs)
            if full is not None:
                self.kwargs = full
        self.params = dict(params or {})
        self._snapshot = None
        self._fingerprint = None
        self._mdp = None

    @classmethod
    def snapshot(cls, env):
        """The spec of ``env`` as it is now: it keeps a private deep copy (``copy.deepcopy(env)``), and
        builds by deep-copying that copy, so later changes to ``env`` (or to a built environment) never
        reach it.  Its fingerprint hashes the copy's class and :meth:`BaseEnvironment.snapshot_identity`.

        Raises:
            ArloTypeError: ``env`` is not a BaseEnvironment.
            ArloValueError: ``env`` cannot be deep-copied (give its class ``__deepcopy__`` or
                ``__reduce_ex__``, as :class:`stages.mujoco.BaseMujoco` does).
        """
        if not isinstance(env, BaseEnvironment):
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
    def is_snapshot(self):
        """True for a snapshot of an instance, False for a recipe."""
        return self._snapshot is not None

    # -- building -------------------------------------------------------------------------------------
    def build(self, seed=None):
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

    def with_params(self, **params):
        """A new spec whose built environment also has these members set."""
        if self._snapshot is not None:
            return EnvSpec._of_snapshot(self._snapshot, {**self.params, **params})
        return EnvSpec(self.factory, self.kwargs, {**self.params, **params})

    def wrapped(self, wrapper_cls, **wrapper_kwargs):
        """A new (recipe) spec for ``wrapper_cls(env=<this env>, **wrapper_kwargs)``."""
        return EnvSpec(wrapper_cls, {"env": self, **wrapper_kwargs})

    @property
    def inner(self):
        """The spec of the wrapped environment, or None for an unwrapped one."""
        if self._snapshot is not None:
            inner = getattr(self._snapshot, "env", None) if isinstance(self._snapshot, BaseWrapper) else None
            return None if inner is None else EnvSpec.snapshot(inner)
        return self.kwargs.get("env") if isinstance(self.kwargs.get("env"), EnvSpec) else None

    # -- what a script reads from an environment ------------------------------------------------------
    def mdp_info(self):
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
    def info(self):
        """MushroomRL's ``MDPInfo`` of the environment (as ``BaseEnvironment.info``)."""
        return self.mdp_info()

    @property
    def observation_space(self):
        return self.mdp_info().observation_space

    @property
    def action_space(self):
        return self.mdp_info().action_space

    @property
    def gamma(self):
        return self.mdp_info().gamma

    @property
    def horizon(self):
        return self.mdp_info().horizon

    def get_params(self, params_names):
        """The values of the named members of the environment this spec builds (copies).

        Raises:
            ArloValueError: on a name that is not a member of the environment.
        """
        env = self._snapshot if self._snapshot is not None and not self.params else self.build()
        return env.get_params(params_names)

    def __getattr__(self, name):
        # only called for names the class does not define: explain the ones an environment has
        if not name.startswith("_") and (name in _ENV_ONLY or hasattr(BaseEnvironment, name)):
            raise AttributeError(f"'EnvSpec' object has no attribute {name!r}: an EnvSpec is an immutable "
                                 f"snapshot or recipe of an environment; call spec.build(seed) (or "
                                 f"arlo_dag.build_env(spec, seed)) for an environment to use.")
        raise AttributeError(f"'EnvSpec' object has no attribute {name!r}")

    # -- identity -------------------------------------------------------------------------------------
    def fingerprint(self):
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

    def _unhashable_reason(self, exc):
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

    def __arlo_hash__(self):
        return self.fingerprint()

    def __eq__(self, other):
        if self is other:
            return True
        if not isinstance(other, EnvSpec):
            return False
        try:
            return self.fingerprint() == other.fingerprint()
        except Unhashable:
            return False

    def __hash__(self):
        try:
            return hash(self.fingerprint())
        except Unhashable:
            return id(self)

    def __getstate__(self):
        return {"factory": self.factory, "kwargs": self.kwargs, "params": self.params, "snapshot": self._snapshot}

    def __setstate__(self, state):
        self.factory, self.kwargs, self.params = state["factory"], state["kwargs"], state["params"]
        self._snapshot = state.get("snapshot")
        self._fingerprint = None
        self._mdp = None

    def __repr__(self):
        name = getattr(self.factory, "__qualname__", repr(self.factory))
        params = f", params={self.params!r}" if self.params else ""
        if self._snapshot is not None:
            return f"EnvSpec(snapshot of {name} '{self._snapshot.obj_name}'{params})"
        shown = {k: v for k, v in self.kwargs.items() if k not in _UNHASHED_ENV_KWARGS}
        return f"EnvSpec({name}, {shown}{params})"


def as_env_spec(env, what="env"):
    """The EnvSpec of a BaseEnvironment (a snapshot of it as it is now) or an EnvSpec (itself);
    None stays None.

    Raises:
        ArloTypeError: for anything else.
    """
    if env is None or isinstance(env, EnvSpec):
        return env
    if isinstance(env, BaseEnvironment):
        return EnvSpec.snapshot(env)
    raise ArloTypeError(f"'{what}' must be a BaseEnvironment or an EnvSpec, got {type(env).__name__}.")


def env_info(env):
    """The ``MDPInfo`` of an EnvSpec (built once, then remembered) or of a BaseEnvironment."""
    if isinstance(env, EnvSpec):
        return env.mdp_info()
    if isinstance(env, BaseEnvironment):
        return env.info
    raise ArloTypeError(f"'env' must be a BaseEnvironment or an EnvSpec, got {type(env).__name__}.")


def build_env(env, seed=None):
    """An environment instance from an EnvSpec (built fresh) or a BaseEnvironment (deep-copied)."""
    if isinstance(env, EnvSpec):
        return env.build(seed)
    if isinstance(env, BaseEnvironment):
        new = copy.deepcopy(env)
        if seed is not None:
            new.seed(int(seed))
            new.set_local_prng(int(seed))
        return new
    raise ArloTypeError(f"'env' must be a BaseEnvironment or an EnvSpec, got {type(env).__name__}.")


_SIGNATURES = MemoDict()  # a memo: never part of a cache key


def _init_signature(cls):
    """``(signature of cls.__init__, name of self, names of **kwargs, has *args)``, cached per class."""
    found = _SIGNATURES.get(cls)
    if found is None or found[0] is not cls.__init__:
        sig = inspect.signature(cls.__init__)
        params = list(sig.parameters.values())
        var_kw = tuple(p.name for p in params if p.kind is inspect.Parameter.VAR_KEYWORD)
        var_pos = any(p.kind is inspect.Parameter.VAR_POSITIONAL for p in params)
        found = (cls.__init__, sig, params[0].name if params else None, var_kw, var_pos)
        _SIGNATURES[cls] = found
    return found[1:]


def _record_init_kwargs(cls, args, kwargs):
    """The keyword arguments ``cls(*args, **kwargs)`` is built with, defaults included (None: not possible).

    Defaults are recorded so that two environments built the same way, one spelling a default out,
    have the same spec and fingerprint.  Arguments are copied (see :func:`_snapshot`).
    """
    try:
        sig, self_name, var_kw, var_pos = _init_signature(cls)
        if var_pos:
            return None  # *args: cannot be rebuilt by keyword
        bound = sig.bind(None, *args, **kwargs)
        bound.apply_defaults()
        init_kwargs = dict(bound.arguments)
        init_kwargs.pop(self_name, None)
        for name in var_kw:
            init_kwargs.update(init_kwargs.pop(name, {}))
    except (TypeError, ValueError):
        return None
    return {k: _snapshot(v) for k, v in init_kwargs.items()}


def _snapshot(value):
    """A private copy of a constructor argument (environments and specs are kept as they are), so a
    caller mutating the array it passed does not change the recipe."""
    if isinstance(value, (BaseEnvironment, EnvSpec)) or value is None or isinstance(value, (bool, int, float, str)):
        return value
    try:
        return copy.deepcopy(value)
    except Exception:  # noqa: BLE001 - an argument that cannot be copied is recorded as it is
        return value


def _generator_state(value):
    """A numpy generator as the state that determines its draws (other values unchanged)."""
    if isinstance(value, np.random.Generator):
        return {"numpy.random.Generator": type(value.bit_generator).__name__, "state": value.bit_generator.state}
    if isinstance(value, np.random.RandomState):
        return {"numpy.random.RandomState": value.get_state(legacy=False)}
    return value


class BaseEnvironment(AbstractUnit, metaclass=ABCMeta):
    """Base of every environment (§20.1); subclass it for your own.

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
      (``stages.mujoco.BaseMujoco`` does both).

    A member that cannot be hashed and is not declared makes the fingerprint raise
    :class:`~arlo_dag.identity.hashing.Unhashable`: the stages then run uncached, never on a guessed key.

    The constructor's keyword arguments (defaults included, copied) are recorded when the object is
    created, so :meth:`recipe_spec` needs no code in a subclass, MushroomRL multiple inheritance
    included (``class MyEnv(BaseEnvironment, SomeMushroomEnv)``).
    """

    #: Members carried into every copy but left out of the fingerprint: logging-only settings, the
    #: constructor record (the state itself is hashed) and caches.  Extend it in a subclass with
    #: ``unhashed_members = BaseEnvironment.unhashed_members + ("my_cache",)``.
    unhashed_members = ("logger", "verbosity", "log_mode", "checkpoint_log_path", "obj_name", "_init_kwargs",
                        "_param_overrides", "_box_sampling")

    def __new__(cls, *args, **kwargs):
        obj = super().__new__(cls)
        obj._init_kwargs = _record_init_kwargs(cls, args, kwargs)
        obj._param_overrides = {}
        return obj

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process"):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        for member in ("observation_space", "action_space", "gamma", "horizon"):
            if not hasattr(self, member):
                setattr(self, member, None)

    # -- snapshot and recipe ---------------------------------------------------------------------------
    def to_spec(self):
        """The :class:`EnvSpec` of this environment as it is now: a snapshot (see :meth:`EnvSpec.snapshot`)."""
        return EnvSpec.snapshot(self)

    def snapshot_identity(self):
        """What identifies this environment's behaviour now; hashed, with the class, into the
        fingerprint of its snapshot.

        Default: ``__dict__`` without :attr:`unhashed_members`, numpy generators by their
        bit-generator state.  Override it when a member holds an object the hasher cannot read (a C
        object): return plain values (numbers, strings, arrays, dicts, lists) that determine it.
        """
        skip = set(type(self).unhashed_members)
        return {k: _generator_state(v) for k, v in self.__dict__.items() if k not in skip}

    def __arlo_hash__(self):
        return {"class": type(self), "state": self.snapshot_identity()}

    def recipe_spec(self):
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
    def step(self, action):
        """Apply ``action``; return ``(observation, reward, absorbing, info)``."""

    @abstractmethod
    def reset(self, state=None):
        """Reset to ``state`` (or a fresh initial state) and return the observation."""

    def render(self, mode="human"):
        pass

    def close(self):
        pass

    def seed(self, seed=None):
        """Reseed: calls :meth:`set_local_prng` (every source of randomness uses ``local_prng``)."""
        if seed is not None:
            self.set_local_prng(seed)

    def stop(self):
        pass

    def unwrapped(self):
        return self

    @property
    def info(self):
        """MushroomRL's ``MDPInfo``: observation space, action space, gamma, horizon."""
        if self.observation_space is None or self.action_space is None:
            raise ArloValueError(f"Environment '{self.obj_name}' has no observation or action space set.")
        mdp = getattr(self, "_mdp_info", None)  # MushroomRL environments keep theirs (with their dt)
        if (mdp is not None and mdp.observation_space is self.observation_space
                and mdp.action_space is self.action_space and mdp.gamma == self.gamma
                and mdp.horizon == self.horizon):
            return mdp
        return MDPInfo(self.observation_space, self.action_space, self.gamma, self.horizon, self._info_dt())

    def _info_dt(self):
        """The control time step reported in :attr:`info` (MushroomRL's, else ``self.dt``, else 0.1)."""
        mdp = getattr(self, "_mdp_info", None)
        if mdp is not None:
            return mdp.dt
        return getattr(self, "dt", 0.1)

    # -- sampling ----------------------------------------------------------------------------------------
    def _sample_from_box(self, space):
        """One sample inside a Box (uniform where bounded, as gym's ``Box.sample``)."""
        if not isinstance(space, Box):
            raise ArloTypeError(f"Environment '{self.obj_name}': can only sample from a Box, got "
                                f"{type(space).__name__}.")
        cache = self.__dict__.setdefault("_box_sampling", {})  # id(space) -> (space, low, high, all bounded)
        cached = cache.get(id(space))
        if cached is None or cached[0] is not space:
            low, high = np.broadcast_to(space.low, space.shape), np.broadcast_to(space.high, space.shape)
            bounded = bool(np.all(np.isfinite(low)) and np.all(np.isfinite(high)))
            if len(cache) > 8:
                cache.clear()
            cached = cache[id(space)] = (space, low.astype(float), high.astype(float), bounded)
        if cached[3]:  # the usual case: every bound finite (same draws as the general path below)
            return self.local_prng.uniform(cached[1], cached[2])
        low, high = cached[1], cached[2]
        lo_b, hi_b = np.isfinite(low), np.isfinite(high)
        sample = np.empty(space.shape)
        both, none_ = lo_b & hi_b, ~lo_b & ~hi_b
        sample[both] = self.local_prng.uniform(low[both], high[both])
        sample[none_] = self.local_prng.normal(size=none_.sum())
        only_lo, only_hi = lo_b & ~hi_b, ~lo_b & hi_b
        sample[only_lo] = low[only_lo] + self.local_prng.exponential(size=only_lo.sum())
        sample[only_hi] = high[only_hi] - self.local_prng.exponential(size=only_hi.sum())
        return sample

    def sample_from_box_action_space(self):
        return self._sample_from_box(self.action_space)

    def sample_from_box_observation_space(self):
        return self._sample_from_box(self.observation_space)

    # -- parameters ---------------------------------------------------------------------------------------
    def set_params(self, params_dict):
        """Set members by name (recorded, so the environment's :meth:`recipe_spec` rebuilds them).

        Raises:
            ArloValueError: on a name that is not a member of this environment.
        """
        for name, value in params_dict.items():
            if not hasattr(self, name):
                raise ArloValueError(f"Environment '{self.obj_name}' has no member '{name}'.")
            setattr(self, name, value)
            self._param_overrides[name] = value

    def get_params(self, params_names):
        """The current values of the named members.

        Raises:
            ArloValueError: on a name that is not a member of this environment.
        """
        missing = [n for n in params_names if not hasattr(self, n)]
        if missing:
            raise ArloValueError(f"Environment '{self.obj_name}' has no member(s) {missing}.")
        return {n: copy.deepcopy(getattr(self, n)) for n in params_names}


class BaseWrapper(BaseEnvironment):
    """Base of wrappers (§20.2): delegates everything to ``env``.

    A wrapper travels as a recipe: ``spec.wrapped(MyWrapper, **fitted_state)`` is the spec of
    ``MyWrapper(env=spec.build(seed), **fitted_state)``; its fitted state (arrays, fitted
    scikit-learn transformers, ...) is part of the spec, its fingerprint and its pickle.

    Args:
        env (BaseEnvironment): the environment to wrap.
        obj_name (str, None): default ``'<env.obj_name>_<WrapperClass>'``.
        (and the :class:`AbstractUnit` arguments)

    Raises:
        ArloTypeError: ``env`` is not a BaseEnvironment.
    """

    def __init__(self, env, obj_name=None, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3,
                 n_jobs=1, job_type="process"):
        if not isinstance(env, BaseEnvironment):
            raise ArloTypeError(f"Wrapper '{obj_name or type(self).__name__}': 'env' must be a BaseEnvironment, got "
                                f"{type(env).__name__}.")
        if obj_name is None:
            obj_name = f"{env.obj_name}_{type(self).__name__}"
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.env = env
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.gamma = env.gamma
        self.horizon = env.horizon

    def unwrapped(self):
        return self.env.unwrapped()

    def _info_dt(self):
        return self.env._info_dt()

    def stop(self):
        return self.env.stop()

    def step(self, action):
        return self.env.step(action)

    def reset(self, state=None):
        return self.env.reset(state)

    def render(self, mode="human"):
        return self.env.render(mode)

    def close(self):
        return self.env.close()

    def seed(self, seed=None):
        super().seed(seed)
        return self.env.seed(seed)

    def set_local_prng(self, new_seeder):
        super().set_local_prng(new_seeder)
        self.env.set_local_prng(new_seeder)


class BaseObservationWrapper(BaseWrapper):
    """Wrap observations (§20.3): implement :meth:`observation` and set ``observation_space``."""

    def reset(self, state=None):
        return self.observation(self.env.reset(state))

    def step(self, action):
        observation, reward, absorbing, info = self.env.step(action)
        return self.observation(observation), reward, absorbing, info

    @abstractmethod
    def observation(self, observation):
        """Return the transformed observation."""


class BaseActionWrapper(BaseWrapper):
    """Wrap actions (§20.4): implement :meth:`action` and set ``action_space``."""

    def step(self, action):
        return self.env.step(self.action(action))

    @abstractmethod
    def action(self, action):
        """Return the action the wrapped environment receives."""


class BaseRewardWrapper(BaseWrapper):
    """Wrap rewards (§20.5): implement :meth:`reward`."""

    def step(self, action):
        observation, reward, absorbing, info = self.env.step(action)
        return observation, self.reward(reward), absorbing, info

    @abstractmethod
    def reward(self, reward):
        """Return the transformed reward."""


__all__ += ["Box", "Discrete"]
