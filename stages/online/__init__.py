"""Online model generation blocks on MushroomRL's ``Core``: the base class and evaluation node (:mod:`.base`),
the training loop (:mod:`.loop`), DQN (:mod:`.dqn`), PPO/SAC/DDPG (:mod:`.ac`), GPOMDP (:mod:`.gpomdp`);
:mod:`.model_generation_online` gathers their public names."""

from .._submodules import submodule_getattr

__getattr__ = submodule_getattr(__name__)
