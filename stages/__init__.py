"""The block library of arlo_dag: environments and data generation, data preparation, feature
engineering and model generation blocks, importable by their reference names."""

# The metrics live in arlo_dag.blocks.metrics; issues 2 and 5 name them as importable from ``stages`` too.
from arlo_dag.blocks.metrics import DiscountedReward, TDError  # noqa: F401
from arlo_dag.blocks.time_series import TimeSeriesRollingAverageDiscountedReward  # noqa: F401
from arlo_dag.engine.metric import SomeSpecificMetric  # noqa: F401

from . import (
               data_generation,
               data_preparation,
               default_tuners,  # noqa: F401  (registers the default tuners of §16 with arlo_dag.blocks.registry)
               environments,
               feature_engineering,
               grid_metrics,
               mepol,
               model_generation_offline,
               model_generation_online,
               mujoco,
               networks,
)
from .data_generation import *  # noqa: F401,F403
from .data_preparation import *  # noqa: F401,F403
from .environments import *  # noqa: F401,F403
from .feature_engineering import *  # noqa: F401,F403
from .grid_metrics import *  # noqa: F401,F403
from .mepol import *  # noqa: F401,F403
from .model_generation_offline import *  # noqa: F401,F403
from .model_generation_online import *  # noqa: F401,F403
from .mujoco import *  # noqa: F401,F403
from .networks import *  # noqa: F401,F403

_METRICS = ["DiscountedReward", "SomeSpecificMetric", "TDError", "TimeSeriesRollingAverageDiscountedReward"]

__all__ = [*environments.__all__, *mujoco.__all__, *data_generation.__all__, *mepol.__all__,
           *data_preparation.__all__, *feature_engineering.__all__, *model_generation_offline.__all__,
           *model_generation_online.__all__, *networks.__all__, *grid_metrics.__all__, *_METRICS]
