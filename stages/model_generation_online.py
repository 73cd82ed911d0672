"""Online model generation blocks (§14) on MushroomRL's ``Core``: DQN, PPO, SAC, DDPG, GPOMDP.

The classes live in small modules (``online_common``: the base class, the evaluation node and the
learning-curve plot; ``online_loop``: the training loop; ``online_dqn``; ``online_ac``: PPO, SAC,
DDPG; ``online_gpomdp``) and are re-exported here by their reference names.
"""

from . import online_ac, online_common, online_dqn, online_gpomdp, online_loop
from .online_ac import *  # noqa: F401,F403
from .online_common import *  # noqa: F401,F403
from .online_dqn import *  # noqa: F401,F403
from .online_gpomdp import *  # noqa: F401,F403
from .online_loop import *  # noqa: F401,F403

__all__ = [*online_common.__all__, *online_loop.__all__, *online_dqn.__all__, *online_ac.__all__, *online_gpomdp.__all__]
