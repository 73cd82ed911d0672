"""MuJoCo environments on gymnasium's v5 environments and the ``mujoco`` package.

:class:`BaseMujoco` wraps any gymnasium v5 MuJoCo environment by name; :class:`BaseHalfCheetah`,
:class:`BaseAnt`, :class:`BaseHopper`, :class:`BaseHumanoid`, :class:`BaseSwimmer` and
:class:`BaseWalker2d` fix the name and expose the reference's keyword arguments and defaults
(gym's v3 defaults, which gymnasium's v5 keeps).

The conventions (spaces, ``step()``, horizon, reseeding, copies and snapshot fingerprints) are
written once, in :mod:`stages.environments.mujoco_base`.
"""

from .mujoco_base import MUJOCO_ENVIRONMENTS, BaseMujoco, mujoco_init_args, to_mushroom_space
from .mujoco_envs import BaseAnt, BaseHalfCheetah, BaseHopper, BaseHumanoid, BaseSwimmer, BaseWalker2d

__all__ = ["BaseMujoco", "BaseHalfCheetah", "BaseAnt", "BaseHopper", "BaseHumanoid", "BaseSwimmer",
           "BaseWalker2d", "MUJOCO_ENVIRONMENTS", "to_mushroom_space", "mujoco_init_args"]
