"""Environments of the block library: MushroomRL's classic ones (:mod:`.classic`: grid world, car on hill,
cart-pole, inverted pendulum, LQG) and gymnasium's MuJoCo ones (:mod:`.mujoco`, gathering :mod:`.mujoco_base`
and :mod:`.mujoco_envs`)."""

from .._submodules import submodule_getattr

__getattr__ = submodule_getattr(__name__)
