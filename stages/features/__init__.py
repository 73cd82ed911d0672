"""Feature engineering blocks (:mod:`.engineering`), the feature selection algorithms they run
(:mod:`.selection`) and the environment wrappers that apply a selection or a feature map (:mod:`.wrappers`)."""

from .._submodules import submodule_getattr

__getattr__ = submodule_getattr(__name__)
