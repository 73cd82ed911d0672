"""arlo_dag: automated reinforcement learning as a cached DAG of pure stages.

The public API: units of the ARLO reference (hyper-parameters, datasets, environments, blocks,
pipelines, metrics) and the engine (stores, executors, plans).  Concrete blocks and environments
live in the ``stages`` package.
"""

from . import automatic, input_loaders, metrics, tuners
from .automatic import *  # noqa: F401,F403
from .block import Block, BlockOutput, Capabilities, stage
from .cache import DEFAULT_CACHE_DIR, Store
from .dag import Plan, Source, StageNode, compile_plan
from .dataset import BaseDataSet, TabularDataSet, read_parquet, write_parquet
from .environment import (
                          BaseActionWrapper,
                          BaseEnvironment,
                          BaseObservationWrapper,
                          BaseRewardWrapper,
                          BaseWrapper,
                          Box,
                          Discrete,
                          EnvSpec,
                          as_env_spec,
                          build_env,
                          env_info,
)
from .errors import (
                          ArloError,
                          ArloTypeError,
                          ArloValueError,
                          CacheEntryUnreadableError,
                          CacheError,
                          CapabilityError,
                          DataSetError,
                          HyperParameterError,
                          PipelineConsistencyError,
                          PipelineFileError,
                          SchedulerUnreachableError,
                          StageError,
)
from .executor import DaskExecutor, RunResult, SerialExecutor, StageRecord, make_executor
from .hashing import MemoDict, Unhashable, code_fingerprint, hash_value, register_hasher
from .hyperparameter import Categorical, HyperParameter, Integer, Numerical, Real
from .input_loaders import *  # noqa: F401,F403
from .kinds import DataGeneration, DataPreparation, FeatureEngineering, ModelGeneration
from .logger import Logger
from .metrics import *  # noqa: F401,F403
from .pipeline import OfflineRLPipeline, OnlineRLPipeline, RLPipeline
from .policy import BasePolicy
from .tuners import *  # noqa: F401,F403
from .tuners.results import load_tuning
from .unit import AbstractUnit, load

__version__ = "0.1.0"

__all__ = [
    "AbstractUnit", "load", "Logger",
    "HyperParameter", "Numerical", "Real", "Integer", "Categorical",
    "BaseDataSet", "TabularDataSet", "read_parquet", "write_parquet",
    "EnvSpec", "BaseEnvironment", "BaseWrapper", "BaseObservationWrapper", "BaseActionWrapper",
    "BaseRewardWrapper", "Box", "Discrete", "as_env_spec", "build_env", "env_info",
    "Block", "BlockOutput", "Capabilities", "stage", "BasePolicy",
    "DataGeneration", "DataPreparation", "FeatureEngineering", "ModelGeneration",
    "RLPipeline", "OnlineRLPipeline", "OfflineRLPipeline",
    "Store", "DEFAULT_CACHE_DIR", "Plan", "Source", "StageNode", "compile_plan",
    "SerialExecutor", "DaskExecutor", "make_executor", "RunResult", "StageRecord",
    "hash_value", "Unhashable", "register_hasher", "MemoDict", "code_fingerprint",
    "ArloError", "ArloTypeError", "ArloValueError", "HyperParameterError", "DataSetError",
    "PipelineConsistencyError", "CapabilityError", "StageError", "CacheError", "CacheEntryUnreadableError",
    "PipelineFileError",
    "SchedulerUnreachableError",
    "load_tuning",
    "__version__",
    *metrics.__all__, *input_loaders.__all__, *automatic.__all__, *tuners.__all__,
]
