"""The named MuJoCo environments: :class:`BaseHalfCheetah`, :class:`BaseAnt`,
:class:`BaseHopper`, :class:`BaseHumanoid`, :class:`BaseSwimmer` and :class:`BaseWalker2d` fix the
gymnasium v5 environment of :class:`~stages.environments.mujoco_base.BaseMujoco` and expose the reference's keyword
arguments and defaults (gym's v3 defaults, which gymnasium's v5 keeps), in the reference's order.
Each passes its arguments on with :func:`~stages.environments.mujoco_base.mujoco_init_args`: the unit arguments,
``gamma`` and ``horizon`` to BaseMujoco, the others to gymnasium."""

import numpy as np

from .mujoco_base import BaseMujoco, mujoco_init_args

__all__ = ["BaseHalfCheetah", "BaseAnt", "BaseHopper", "BaseHumanoid", "BaseSwimmer", "BaseWalker2d"]


def _subclass_init(env_name, defaults_doc):
    """Docstring helper for the named subclasses."""
    return (f"Gymnasium's ``{env_name}-v5``.\n\n    Args:\n        obj_name (str), the AbstractUnit arguments, "
            f"gamma (float, 0.99), horizon (int, 1000),\n        {defaults_doc}\n\n    Raises:\n        ArloValueError: "
            "an XML file that does not exist, a bad gamma or horizon.\n    ")


class BaseHalfCheetah(BaseMujoco):
    __doc__ = _subclass_init("HalfCheetah", "xml_file ('half_cheetah.xml'), forward_reward_weight (1.0), "
                             "ctrl_cost_weight (0.1), reset_noise_scale (0.1), "
                             "exclude_current_positions_from_observation (True).")
    env_name = "HalfCheetah"

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", gamma=0.99, horizon=1000, xml_file="half_cheetah.xml", forward_reward_weight=1.0,
                 ctrl_cost_weight=0.1, reset_noise_scale=0.1, exclude_current_positions_from_observation=True):
        super().__init__(**mujoco_init_args(locals()))


class BaseAnt(BaseMujoco):
    __doc__ = _subclass_init("Ant", "xml_file ('ant.xml'), ctrl_cost_weight (0.5), contact_cost_weight (5e-4), "
                             "healthy_reward (1.0), terminate_when_unhealthy (True), healthy_z_range ((0.2, 1.0)), "
                             "contact_force_range ((-1.0, 1.0)), reset_noise_scale (0.1), "
                             "exclude_current_positions_from_observation (True), forward_reward_weight (1.0).")
    env_name = "Ant"

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", gamma=0.99, horizon=1000, xml_file="ant.xml", ctrl_cost_weight=0.5,
                 contact_cost_weight=5e-4, healthy_reward=1.0, terminate_when_unhealthy=True, healthy_z_range=(0.2, 1.0),
                 contact_force_range=(-1.0, 1.0), reset_noise_scale=0.1, exclude_current_positions_from_observation=True,
                 forward_reward_weight=1.0):
        super().__init__(**mujoco_init_args(locals()))


class BaseHopper(BaseMujoco):
    __doc__ = _subclass_init("Hopper", "xml_file ('hopper.xml'), forward_reward_weight (1.0), ctrl_cost_weight (1e-3), "
                             "healthy_reward (1.0), terminate_when_unhealthy (True), healthy_state_range "
                             "((-100, 100)), healthy_z_range ((0.7, inf)), healthy_angle_range ((-0.2, 0.2)), "
                             "reset_noise_scale (5e-3), exclude_current_positions_from_observation (True).")
    env_name = "Hopper"

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", gamma=0.99, horizon=1000, xml_file="hopper.xml", forward_reward_weight=1.0,
                 ctrl_cost_weight=1e-3, healthy_reward=1.0, terminate_when_unhealthy=True,
                 healthy_state_range=(-100.0, 100.0), healthy_z_range=(0.7, float("inf")),
                 healthy_angle_range=(-0.2, 0.2), reset_noise_scale=5e-3,
                 exclude_current_positions_from_observation=True):
        super().__init__(**mujoco_init_args(locals()))


class BaseHumanoid(BaseMujoco):
    __doc__ = _subclass_init("Humanoid", "xml_file ('humanoid.xml'), forward_reward_weight (1.25), "
                             "ctrl_cost_weight (0.1), contact_cost_weight (5e-7), contact_cost_range ((-inf, 10)), "
                             "healthy_reward (5.0), terminate_when_unhealthy (True), healthy_z_range ((1.0, 2.0)), "
                             "reset_noise_scale (1e-2), exclude_current_positions_from_observation (True).")
    env_name = "Humanoid"

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", gamma=0.99, horizon=1000, xml_file="humanoid.xml", forward_reward_weight=1.25,
                 ctrl_cost_weight=0.1, contact_cost_weight=5e-7, contact_cost_range=(-np.inf, 10.0),
                 healthy_reward=5.0, terminate_when_unhealthy=True, healthy_z_range=(1.0, 2.0),
                 reset_noise_scale=1e-2, exclude_current_positions_from_observation=True):
        super().__init__(**mujoco_init_args(locals()))


class BaseSwimmer(BaseMujoco):
    __doc__ = _subclass_init("Swimmer", "xml_file ('swimmer.xml'), forward_reward_weight (1.0), ctrl_cost_weight "
                             "(1e-4), reset_noise_scale (0.1), exclude_current_positions_from_observation (True).")
    env_name = "Swimmer"

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", gamma=0.99, horizon=1000, xml_file="swimmer.xml", forward_reward_weight=1.0,
                 ctrl_cost_weight=1e-4, reset_noise_scale=0.1, exclude_current_positions_from_observation=True):
        super().__init__(**mujoco_init_args(locals()))


class BaseWalker2d(BaseMujoco):
    __doc__ = _subclass_init("Walker2d", "xml_file ('walker2d.xml'), forward_reward_weight (1.0), ctrl_cost_weight "
                             "(1e-3), healthy_reward (1.0), terminate_when_unhealthy (True), healthy_z_range "
                             "((0.8, 2.0)), healthy_angle_range ((-1.0, 1.0)), reset_noise_scale (5e-3), "
                             "exclude_current_positions_from_observation (True).")
    env_name = "Walker2d"

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process", gamma=0.99, horizon=1000, xml_file="walker2d.xml", forward_reward_weight=1.0,
                 ctrl_cost_weight=1e-3, healthy_reward=1.0, terminate_when_unhealthy=True, healthy_z_range=(0.8, 2.0),
                 healthy_angle_range=(-1.0, 1.0), reset_noise_scale=5e-3,
                 exclude_current_positions_from_observation=True):
        super().__init__(**mujoco_init_args(locals()))
