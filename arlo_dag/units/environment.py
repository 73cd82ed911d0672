"""Environments: :class:`EnvSpec`, :class:`BaseEnvironment` and the base wrappers.

This module gathers them; each lives in a module of its own: :mod:`~arlo_dag.units.env_spec`
(``EnvSpec``, ``as_env_spec``, ``build_env``, ``env_info`` and the ``AbstractEnvironment`` interface),
:mod:`~arlo_dag.units.env_base` (``BaseEnvironment``), :mod:`~arlo_dag.units.env_wrappers` (the base
wrappers) and :mod:`~arlo_dag.units.env_recording` (how a constructor call is recorded).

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

from typing import TYPE_CHECKING, Any

from arlo_dag.core import spaces as _spaces
from arlo_dag.units.env_base import BaseEnvironment
from arlo_dag.units.env_spec import AbstractEnvironment, EnvSpec, as_env_spec, build_env, env_info
from arlo_dag.units.env_wrappers import BaseActionWrapper, BaseObservationWrapper, BaseRewardWrapper, BaseWrapper

if TYPE_CHECKING:  # at run time, read through __getattr__ below
    from arlo_dag.core.spaces import Box, Discrete

__all__ = ["EnvSpec", "BaseEnvironment", "BaseWrapper", "BaseObservationWrapper", "BaseActionWrapper",
           "BaseRewardWrapper", "as_env_spec", "build_env", "env_info", "AbstractEnvironment", "Box", "Discrete"]


def __getattr__(name: str) -> Any:
    """``Box`` and ``Discrete``: MushroomRL's spaces, imported on first use (see :mod:`arlo_dag.core.spaces`)."""
    if name in ("Box", "Discrete"):
        return getattr(_spaces, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
