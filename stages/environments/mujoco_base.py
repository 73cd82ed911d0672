""":class:`BaseMujoco`: any gymnasium v5 MuJoCo environment, by name, as a BaseEnvironment.

(The named environments are in :mod:`stages.environments.mujoco_envs`; :mod:`stages.environments.mujoco` gathers both.)

Conventions:

- spaces are MushroomRL ``Box`` / ``Discrete``;
- ``step()`` returns ``(observation, reward, absorbing, info)`` with ``absorbing`` = gymnasium's
  ``terminated``; a step counter ends the episode at ``horizon``: the step that reaches it carries
  ``info['horizon_reached'] = True`` (a time limit is not an absorbing state, so ``absorbing`` stays
  gymnasium's flag; every consumer — MushroomRL's ``Core``, the data generation blocks, the metrics —
  stops at ``horizon`` steps);
- ``seed()`` and ``set_local_prng()`` really reseed: ``local_prng``, gymnasium's ``np_random`` (through
  ``reset(seed=...)``) and its action space;
- a copy or a pickle (``copy.deepcopy``, cloudpickle) rebuilds gymnasium's environment (its C
  objects) from the constructor's arguments, then restores every Python member of this object and of
  gymnasium's environment (``gamma``, ``horizon``, ``mujoco_env._ctrl_cost_weight``, ``init_qpos``,
  ... as they are now), the full simulator state, the step counter and the generators, so it
  continues exactly as the original; a model changed in place (``mujoco_env.model.opt.timestep``)
  travels too;
- the fingerprint of a snapshot (what ``learn()`` takes) hashes those Python members, the simulator
  state, the generators' states and a digest of the compiled model (:meth:`BaseMujoco.snapshot_identity`).
"""

import copy
import hashlib
import importlib
import os

import mujoco
import numpy as np
from gymnasium import spaces as gym_spaces
from gymnasium.envs.mujoco import mujoco_env as _gym_mujoco_env

from arlo_dag import BaseEnvironment, Box, Discrete
from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.unit import UNIT_DEFAULTS, AbstractUnit, unit_args_from
from arlo_dag.units.env_recording import generator_state

__all__ = ["BaseMujoco", "MUJOCO_ENVIRONMENTS", "to_mushroom_space", "mujoco_init_args"]

# gymnasium v5 MuJoCo environments: name -> "module:Class" under gymnasium.envs.mujoco
MUJOCO_ENVIRONMENTS = {
    "Ant": "ant_v5:AntEnv",
    "HalfCheetah": "half_cheetah_v5:HalfCheetahEnv",
    "Hopper": "hopper_v5:HopperEnv",
    "Humanoid": "humanoid_v5:HumanoidEnv",
    "HumanoidStandup": "humanoidstandup_v5:HumanoidStandupEnv",
    "InvertedDoublePendulum": "inverted_double_pendulum_v5:InvertedDoublePendulumEnv",
    "InvertedPendulum": "inverted_pendulum_v5:InvertedPendulumEnv",
    "Pusher": "pusher_v5:PusherEnv",
    "Reacher": "reacher_v5:ReacherEnv",
    "Swimmer": "swimmer_v5:SwimmerEnv",
    "Walker2d": "walker2d_v5:Walker2dEnv",
}

# Members of gymnasium's environment that are not carried as values: the C objects (rebuilt from
# the constructor's arguments, the model copied when it was changed), the renderer (display only),
# the spaces (derived from the model) and the generators (carried by their states).
_GYM_REBUILT = ("model", "data", "mujoco_renderer", "action_space", "observation_space", "_np_random")


def _model_digest(model):
    """sha256 of MuJoCo's binary (MJB) dump of a compiled model: changes with any of its values."""
    buf = np.empty(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return hashlib.sha256(buf.tobytes()).hexdigest()


def _gym_members(env):
    return {k: v for k, v in vars(env).items() if k not in _GYM_REBUILT}


def to_mushroom_space(space, what="space"):
    """MushroomRL's ``Box`` / ``Discrete`` for a gymnasium ``Box`` / ``Discrete``.

    Raises:
        ArloTypeError: any other gymnasium space.
    """
    if isinstance(space, gym_spaces.Box):
        return Box(np.asarray(space.low, dtype=float), np.asarray(space.high, dtype=float))
    if isinstance(space, gym_spaces.Discrete):
        return Discrete(int(space.n))
    raise ArloTypeError(f"{what}: only gymnasium Box and Discrete spaces convert to MushroomRL, got "
                        f"{type(space).__name__}.")


def _env_class(env_name, obj_name):
    """The gymnasium v5 class for ``env_name`` ('Hopper' or 'Hopper-v5').

    Raises:
        ArloValueError: an unknown name, or a version other than v5.
    """
    if not isinstance(env_name, str):
        raise ArloTypeError(f"BaseMujoco '{obj_name}': 'env_name' must be a str, got {env_name!r}.")
    name, _, version = env_name.partition("-")
    if name not in MUJOCO_ENVIRONMENTS or version not in ("", "v5"):
        raise ArloValueError(f"BaseMujoco '{obj_name}': unknown MuJoCo environment {env_name!r}; expected one of "
                             f"{sorted(MUJOCO_ENVIRONMENTS)} (gymnasium v5, optionally spelt '<Name>-v5').")
    module, cls = MUJOCO_ENVIRONMENTS[name].split(":")
    return getattr(importlib.import_module(f"gymnasium.envs.mujoco.{module}"), cls)


def _check_xml_file(xml_file, obj_name):
    """Resolve ``xml_file`` as gymnasium does (its assets folder unless the path starts with '.', '/'
    or '~') and check the file exists.

    Raises:
        ArloValueError: the file does not exist.
    """
    if not isinstance(xml_file, str) or not xml_file:
        raise ArloTypeError(f"BaseMujoco '{obj_name}': 'xml_file' must be a non-empty str, got {xml_file!r}.")
    if xml_file.startswith((".", "/")):
        full = xml_file
    elif xml_file.startswith("~"):
        full = os.path.expanduser(xml_file)
    else:
        full = os.path.join(os.path.dirname(_gym_mujoco_env.__file__), "assets", xml_file)
    if not os.path.isfile(full):
        raise ArloValueError(f"BaseMujoco '{obj_name}': the MuJoCo XML file {xml_file!r} does not exist "
                             f"(looked for {full!r}).")


def _rebuild(spec, state):
    """Inverse of :meth:`BaseMujoco.__reduce_ex__`: a fresh environment with ``state`` restored."""
    env = spec.build()
    env._restore_state(state)
    return env


class BaseMujoco(BaseEnvironment):
    """A gymnasium v5 MuJoCo environment as a :class:`BaseEnvironment`.

    Args:
        obj_name (str): the name.
        env_name (str, None): which environment ('Hopper', 'Ant', ... or 'Hopper-v5'; see
            ``MUJOCO_ENVIRONMENTS``); subclasses set it.
        gamma (float, 0.99): the discount factor.
        horizon (int, 1000): episodes end after this many steps.
        env_kwargs (dict, None): keyword arguments of the gymnasium environment (``xml_file``,
            ``forward_reward_weight``, ...).
        (and the :class:`AbstractUnit` arguments)

    Members:
        mujoco_env: the gymnasium environment; n_steps (int): steps since the last reset.

    Raises:
        ArloValueError: an unknown environment name, an XML file that does not exist, gamma not in
            (0, 1], horizon < 1.
        ArloTypeError: ``env_kwargs`` not a dict, or arguments gymnasium's class does not take.
    """

    env_name = None
    #: ``mujoco_env`` holds C objects: copies rebuild it, :meth:`snapshot_identity` hashes what determines it.
    unhashed_members = BaseEnvironment.unhashed_members + ("mujoco_env", "_model_digest")

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", env_name=None, gamma=0.99, horizon=1000, env_kwargs=None):
        env_name = env_name if env_name is not None else type(self).env_name
        if env_name is None:
            raise ArloValueError(f"BaseMujoco '{obj_name}': 'env_name' is needed, one of {sorted(MUJOCO_ENVIRONMENTS)}.")
        env_cls = _env_class(env_name, obj_name)
        if env_kwargs is not None and not isinstance(env_kwargs, dict):
            raise ArloTypeError(f"BaseMujoco '{obj_name}': 'env_kwargs' must be a dict, got {type(env_kwargs).__name__}.")
        env_kwargs = dict(env_kwargs or {})
        if "xml_file" in env_kwargs:
            _check_xml_file(env_kwargs["xml_file"], obj_name)
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ArloValueError(f"BaseMujoco '{obj_name}': 'horizon' must be an int >= 1, got {horizon!r}.")
        if not isinstance(gamma, (int, float, np.floating)) or not 0 < gamma <= 1:
            raise ArloValueError(f"BaseMujoco '{obj_name}': 'gamma' must be in (0, 1], got {gamma!r}.")
        super().__init__(**unit_args_from(locals()))
        self.mujoco_env = self._make_env(env_cls, env_kwargs)
        self.n_steps = 0
        self._initialise_mdp_properties(gamma=gamma, horizon=horizon)
        self._model_digest = _model_digest(self.mujoco_env.model)  # the model as the arguments compile it
        self._reseed(self.seeder)

    def _make_env(self, env_cls, env_kwargs):
        """Build gymnasium's environment; MuJoCo's compiler warnings (e.g. half_cheetah.xml's deprecated
        'settotalmass') go to this environment's logger at debug level instead of MUJOCO_LOG.TXT."""
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda msg: self.logger.debug(f"MuJoCo: {msg}"))
        try:
            return env_cls(**env_kwargs)
        except TypeError as exc:
            raise ArloTypeError(f"BaseMujoco '{self.obj_name}': {env_cls.__name__} rejected its arguments: "
                                f"{exc}") from exc
        finally:
            mujoco.set_mju_user_warning(previous)

    def _initialise_mdp_properties(self, gamma, horizon):
        """Set gamma and horizon and convert gymnasium's spaces to MushroomRL's."""
        self.gamma = float(gamma)
        self.horizon = int(horizon)
        self.action_space = to_mushroom_space(self.mujoco_env.action_space, f"'{self.obj_name}' action space")
        self.observation_space = to_mushroom_space(self.mujoco_env.observation_space,
                                                   f"'{self.obj_name}' observation space")
        self.dt = float(self.mujoco_env.dt)

    # -- dynamics -------------------------------------------------------------------------------------------
    def step(self, action):
        """One step: ``(observation, reward, absorbing, info)``; ``info['horizon_reached']`` at the horizon."""
        return self._update_counter(self.mujoco_env.step(action))

    def _update_counter(self, out_step):
        """The reference's counter on a gymnasium ``step()`` output ``(obs, reward, terminated,
        truncated, info)``: counts the step, marks ``info['horizon_reached']`` at the horizon and returns
        ``(obs, reward, absorbing, info)``."""
        obs, reward, terminated, _, info = out_step
        self.n_steps += 1
        if self.n_steps >= self.horizon:
            info["horizon_reached"] = True
        return obs, reward, terminated, info

    def reset(self, state=None):
        """Reset the simulator (gymnasium's random initial state) and the step counter.

        ``state`` is accepted for MushroomRL's signature and ignored, as in the reference: a MuJoCo
        state is not its observation.
        """
        obs, _ = self.mujoco_env.reset()
        self.n_steps = 0
        return obs

    def render(self, mode="human"):
        return self.mujoco_env.render()

    def close(self):
        self.mujoco_env.close()

    def stop(self):
        pass

    # -- seeding --------------------------------------------------------------------------------------------
    def _reseed(self, seed):
        seed = int(seed)
        AbstractUnit.set_local_prng(self, seed)
        self.mujoco_env.reset(seed=seed)
        self.mujoco_env.action_space.seed(seed)
        self.n_steps = 0

    def seed(self, seed=None):
        """Reseed ``local_prng``, gymnasium's generator (``reset(seed=seed)``) and its action space."""
        if seed is not None:
            self._reseed(seed)

    def set_local_prng(self, new_seeder):
        """As :meth:`seed`: gymnasium's environment has its own generator, reseeded here too."""
        self._reseed(new_seeder)

    # -- parameters -----------------------------------------------------------------------------------------
    def _param_target(self, name):
        if name in self.__dict__ or hasattr(type(self), name):
            return self, name
        for attr in (name, f"_{name}"):
            if hasattr(self.mujoco_env, attr):
                return self.mujoco_env, attr
        return None, None

    def set_params(self, params_dict):
        """Set members of this environment or of ``mujoco_env`` (``ctrl_cost_weight`` sets gymnasium's
        ``_ctrl_cost_weight``); recorded in :meth:`recipe_spec` (a snapshot carries them anyway).

        Raises:
            ArloValueError: a name that is neither.
        """
        for name, value in params_dict.items():
            target, attr = self._param_target(name)
            if target is None:
                raise ArloValueError(f"Environment '{self.obj_name}' has no member '{name}' (nor has its "
                                     f"{type(self.mujoco_env).__name__}).")
            setattr(target, attr, value)
            self._param_overrides[name] = value

    def get_params(self, params_names):
        """The current values of members of this environment or of ``mujoco_env``.

        Raises:
            ArloValueError: a name that is neither.
        """
        out = {}
        for name in params_names:
            target, attr = self._param_target(name)
            if target is None:
                raise ArloValueError(f"Environment '{self.obj_name}' has no member '{name}' (nor has its "
                                     f"{type(self.mujoco_env).__name__}).")
            out[name] = copy.deepcopy(getattr(target, attr))
        return out

    # -- copies, pickles and snapshots ----------------------------------------------------------------------
    def _simulator_state(self):
        env = self.mujoco_env
        sim = np.empty(mujoco.mj_stateSize(env.model, mujoco.mjtState.mjSTATE_INTEGRATION))
        mujoco.mj_getState(env.model, env.data, sim, mujoco.mjtState.mjSTATE_INTEGRATION)
        return sim

    def _capture_state(self):
        env = self.mujoco_env
        members = {k: v for k, v in self.__dict__.items() if k != "mujoco_env"}
        state = {"members": members, "gym_members": _gym_members(env), "sim": self._simulator_state(),
                 "np_random": env.np_random.bit_generator.state,
                 "action_space_rng": env.action_space.np_random.bit_generator.state}
        if _model_digest(env.model) != self._model_digest:  # changed in place: carry the model itself
            state["model"] = env.model
        return state

    def _restore_state(self, state):
        self.__dict__.update(state["members"])
        env = self.mujoco_env
        if "model" in state:
            env.model = state["model"]
            env.data = mujoco.MjData(env.model)
            renderer = getattr(env, "mujoco_renderer", None)
            if renderer is not None:
                renderer.model, renderer.data = env.model, env.data
        env.__dict__.update(state["gym_members"])
        mujoco.mj_setState(env.model, env.data, state["sim"], mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(env.model, env.data)
        env.np_random.bit_generator.state = state["np_random"]
        env.action_space.np_random.bit_generator.state = state["action_space_rng"]

    def __reduce_ex__(self, protocol):
        return _rebuild, (self.recipe_spec(), self._capture_state())

    def snapshot_identity(self):
        """The Python members of this environment and of gymnasium's (generators by state), the
        simulator state, gymnasium's generators and a digest of the compiled model: what a copy
        carries, so two environments with equal identities step identically."""
        env = self.mujoco_env
        return {"members": BaseEnvironment.snapshot_identity(self),
                "gymnasium": {"class": type(env),
                              "members": {k: generator_state(v) for k, v in _gym_members(env).items()}},
                "model": _model_digest(env.model), "simulator": self._simulator_state(),
                "np_random": env.np_random.bit_generator.state,
                "action_space_rng": env.action_space.np_random.bit_generator.state}


def mujoco_init_args(init_locals):
    """The :class:`BaseMujoco` arguments of a named environment's ``__init__``, from its ``locals()``:
    ``obj_name``, ``gamma``, ``horizon`` and the unit arguments by name; every other argument goes
    into ``env_kwargs`` (gymnasium's keyword arguments; lists and tuples as tuples)."""
    args = {k: v for k, v in init_locals.items() if k not in ("self", "__class__")}
    head = {k: args.pop(k) for k in ("obj_name", "gamma", "horizon", *UNIT_DEFAULTS)}
    env_kwargs = {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in args.items()}
    return {**head, "env_kwargs": env_kwargs}
