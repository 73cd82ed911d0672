"""Offline model generation blocks on MushroomRL's batch algorithms: the common base (:mod:`.base`), FQI and
DoubleFQI (:mod:`.fqi`), LSPI (:mod:`.lspi`); :mod:`.model_generation_offline` gathers their public names."""

from .._submodules import submodule_getattr

__getattr__ = submodule_getattr(__name__)
