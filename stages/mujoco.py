"""MuJoCo environments (§20.11-20.17) on gymnasium's v5 environments and the ``mujoco`` package.

:class:`BaseMujoco` wraps any gymnasium v5 MuJoCo environment by name; :class:`BaseHalfCheetah`,
:class:`BaseAnt`, :class:`BaseHopper`, :class:`BaseHumanoid`, :class:`BaseSwimmer` and
:class:`BaseWalker2d` fix the name and expose the reference's keyword arguments and defaults
(gym's v3 defaults, which gymnasium's v5 keeps).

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

from .mujoco_base import MUJOCO_ENVIRONMENTS, BaseMujoco, mujoco_init_args, to_mushroom_space
from .mujoco_envs import BaseAnt, BaseHalfCheetah, BaseHopper, BaseHumanoid, BaseSwimmer, BaseWalker2d

__all__ = ["BaseMujoco", "BaseHalfCheetah", "BaseAnt", "BaseHopper", "BaseHumanoid", "BaseSwimmer",
           "BaseWalker2d", "MUJOCO_ENVIRONMENTS", "to_mushroom_space", "mujoco_init_args"]
