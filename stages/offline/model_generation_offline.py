"""Offline model generation blocks wrapping MushroomRL's batch algorithms.

Each lives in a module of its own: :mod:`stages.offline.base` (the common base class and the helpers
of every offline stage), :mod:`stages.offline.fqi` (FQI, DoubleFQI), :mod:`stages.offline.lspi`
(LSPI).  This module gathers their public names.
"""

from .base import ModelGenerationMushroomOffline, q_approximator_params, seed_global_generators
from .fqi import (
    ModelGenerationMushroomOfflineDoubleFQI,
    ModelGenerationMushroomOfflineFQI,
    check_estimator_keywords,
    check_regressor_class,
    double_fqi_stage,
    estimator_arguments,
    fqi_stage,
)
from .lspi import ModelGenerationMushroomOfflineLSPI, lspi_stage

__all__ = ["ModelGenerationMushroomOffline", "ModelGenerationMushroomOfflineFQI",
           "ModelGenerationMushroomOfflineDoubleFQI", "ModelGenerationMushroomOfflineLSPI", "fqi_stage",
           "double_fqi_stage", "lspi_stage", "q_approximator_params", "seed_global_generators",
           "check_regressor_class", "check_estimator_keywords", "estimator_arguments"]
