"""The :class:`BasePolicy` container (§21) every model generation block outputs."""

from .errors import ArloValueError
from .unit import AbstractUnit

__all__ = ["BasePolicy", "REGRESSOR_TYPES"]

REGRESSOR_TYPES = ("action_regressor", "q_regressor", "generic_regressor")


class BasePolicy(AbstractUnit):
    """A learnt policy.

    Args:
        policy: a MushroomRL policy, or any object with ``draw_action(state)``.
        regressor_type (str): 'action_regressor', 'q_regressor' or 'generic_regressor'.
        approximator (None): the approximator (anything with ``predict()`` on one or many samples);
            with it, :class:`DiscountedReward` can evaluate in batch.
        obj_name (str, 'policy'), and the :class:`AbstractUnit` arguments.

    Raises:
        ArloValueError: on an unknown ``regressor_type`` or a policy without ``draw_action``.
    """

    def __init__(self, policy, regressor_type, approximator=None, obj_name="policy", seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        if regressor_type not in REGRESSOR_TYPES:
            raise ArloValueError(f"BasePolicy '{obj_name}': 'regressor_type' must be one of {REGRESSOR_TYPES}, "
                                 f"got {regressor_type!r}.")
        if not hasattr(policy, "draw_action"):
            raise ArloValueError(f"BasePolicy '{obj_name}': 'policy' must have a draw_action() method.")
        self.policy = policy
        self.regressor_type = regressor_type
        self.approximator = approximator

    def draw_action(self, state):
        return self.policy.draw_action(state)
