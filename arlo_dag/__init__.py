"""arlo_dag: automated reinforcement learning as a cached DAG of pure stages.

The public API: units of the ARLO reference (hyper-parameters, datasets, environments, blocks,
pipelines, metrics) and the engine (stores, executors, plans).  Concrete blocks and environments
live in the ``stages`` package.
"""

from arlo_dag import tuners
from arlo_dag.blocks import metrics
from arlo_dag.blocks.kinds import DataGeneration, DataPreparation, FeatureEngineering, ModelGeneration
from arlo_dag.blocks.metrics import *  # noqa: F401,F403
from arlo_dag.blocks.pipeline import OfflineRLPipeline, OnlineRLPipeline, RLPipeline
from arlo_dag.core.errors import (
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
from arlo_dag.core.logger import Logger
from arlo_dag.core.unit import AbstractUnit, load
from arlo_dag.engine.block import Block
from arlo_dag.engine.cache import DEFAULT_CACHE_DIR, Store
from arlo_dag.engine.dag import Plan, Source, StageNode, compile_plan
from arlo_dag.engine.executor import DaskExecutor, RunResult, SerialExecutor, StageRecord, make_executor
from arlo_dag.engine.metric import Metric, SomeSpecificMetric, evaluation_stage
from arlo_dag.engine.output import BlockOutput, Capabilities, stage
from arlo_dag.identity.hashing import MemoDict, Unhashable, code_fingerprint, hash_value, register_hasher
from arlo_dag.tuners import *  # noqa: F401,F403
from arlo_dag.tuners import automatic
from arlo_dag.tuners.automatic import *  # noqa: F401,F403
from arlo_dag.tuners.results import load_tuning
from arlo_dag.units import input_loaders
from arlo_dag.units.dataset import BaseDataSet, TabularDataSet, read_parquet, write_parquet
from arlo_dag.units.environment import (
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
from arlo_dag.units.hyperparameter import Categorical, HyperParameter, Integer, Numerical, Real
from arlo_dag.units.input_loaders import *  # noqa: F401,F403
from arlo_dag.units.policy import BasePolicy

__version__ = "0.1.0"

__all__ = [
    "AbstractUnit", "load", "Logger",
    "HyperParameter", "Numerical", "Real", "Integer", "Categorical",
    "BaseDataSet", "TabularDataSet", "read_parquet", "write_parquet",
    "EnvSpec", "BaseEnvironment", "BaseWrapper", "BaseObservationWrapper", "BaseActionWrapper",
    "BaseRewardWrapper", "Box", "Discrete", "as_env_spec", "build_env", "env_info",
    "Block", "BlockOutput", "Capabilities", "stage", "BasePolicy",
    "Metric", "SomeSpecificMetric", "evaluation_stage",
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
