"""Online model generation blocks on MushroomRL's ``Core``: DQN, PPO, SAC, DDPG, GPOMDP.

The classes live in small modules (``base``: the base class, the evaluation node and the
learning-curve plot; ``loop``: the training loop; ``dqn``; ``ac``: PPO, SAC, DDPG; ``gpomdp``) and
are re-exported here by their reference names.
"""

from . import ac, base, dqn, gpomdp, loop
from .ac import *  # noqa: F401,F403
from .base import *  # noqa: F401,F403
from .dqn import *  # noqa: F401,F403
from .gpomdp import *  # noqa: F401,F403
from .loop import *  # noqa: F401,F403

__all__ = [*base.__all__, *loop.__all__, *dqn.__all__, *ac.__all__, *gpomdp.__all__]
