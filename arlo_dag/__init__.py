"""arlo_dag: automated reinforcement learning as a cached DAG of pure stages.

The public API: units of the ARLO reference (hyper-parameters, datasets, environments, blocks,
pipelines, metrics, tuners) and the engine (stores, executors, plans).  Concrete blocks and
environments live in the ``stages`` package.

The public names load lazily (PEP 562): ``import arlo_dag`` imports none of its modules (nor torch,
MushroomRL, Dask or Optuna); ``arlo_dag.X`` or ``from arlo_dag import X`` imports the module that
defines ``X`` on first use.  :data:`__all__` and ``dir(arlo_dag)`` list every public name.
"""

import importlib

from arlo_dag.core.version import __version__

# module -> the public names it defines (a module of the package listed by its own name is exported too)
_EXPORTS = {
    "arlo_dag.core.errors": [
        "ArloError", "ArloTypeError", "ArloValueError", "HyperParameterError", "DataSetError",
        "PipelineConsistencyError", "CapabilityError", "StageError", "CacheError", "CacheEntryUnreadableError",
        "PipelineFileError", "SchedulerUnreachableError",
    ],
    "arlo_dag.core.logger": ["Logger"],
    "arlo_dag.core.unit": ["AbstractUnit", "load"],
    "arlo_dag.units.hyperparameter": ["HyperParameter", "Numerical", "Real", "Integer", "Categorical"],
    "arlo_dag.units.dataset": ["BaseDataSet", "TabularDataSet", "read_parquet", "write_parquet"],
    "arlo_dag.units.dataset_io": ["read_minari", "write_minari", "read_hdf5", "write_hdf5"],
    "arlo_dag.units.environment": [
        "EnvSpec", "BaseEnvironment", "BaseWrapper", "BaseObservationWrapper", "BaseActionWrapper",
        "BaseRewardWrapper", "Box", "Discrete", "as_env_spec", "build_env", "env_info",
    ],
    "arlo_dag.units.env_gym": ["GymEnvironment"],
    "arlo_dag.units.policy": ["BasePolicy"],
    "arlo_dag.units.input_loaders": [
        "InputLoader", "LoadSameEnv", "LoadSameTrainData", "LoadUniformSubSampleWithReplacement",
        "LoadUniformSubSampleWithReplacementAndEnv", "LoadDifferentSizeForEachBlock",
        "LoadDifferentSizeForEachBlockAndEnv",
    ],
    "arlo_dag.engine.block": ["Block"],
    "arlo_dag.engine.output": ["BlockOutput", "Capabilities", "stage"],
    "arlo_dag.engine.metric": ["Metric", "SomeSpecificMetric", "evaluation_stage"],
    "arlo_dag.engine.cache": ["Store", "DEFAULT_CACHE_DIR"],
    "arlo_dag.engine.writer": ["EntriesNotStoredWarning"],
    "arlo_dag.engine.dag": ["Plan", "Source", "StageNode", "compile_plan", "NodeSpec", "PlanContext", "UPSTREAM",
                            "graft_specs"],
    "arlo_dag.engine.executor": ["SerialExecutor", "DaskExecutor", "make_executor", "RunResult", "StageRecord"],
    "arlo_dag.identity.hashing": ["hash_value", "Unhashable", "register_hasher", "MemoDict", "code_fingerprint"],
    "arlo_dag.blocks.kinds": ["DataGeneration", "DataPreparation", "FeatureEngineering", "ModelGeneration"],
    "arlo_dag.blocks.metrics": ["DiscountedReward", "TDError", "batch_actions", "BatchEvaluationWarning"],
    "arlo_dag.blocks.time_series": ["TimeSeriesRollingAverageDiscountedReward"],
    "arlo_dag.blocks.pipeline": ["RLPipeline", "OnlineRLPipeline", "OfflineRLPipeline"],
    "arlo_dag.tuners": [
        "Tuner", "TunerOptuna", "TunerGenetic", "SAMPLERS", "TUNING_MODES", "DEFAULT_RUNS_DIR", "TrialResult",
        "TrialPool", "run_trial", "create_explanatory_heatmap", "SearchStrategy", "Candidate", "OptunaStrategy",
        "GeneticStrategy", "TrialLedger",
    ],
    "arlo_dag.tuners.automatic": [
        "AutoModelGeneration", "AutoFeatureEngineering", "AutoRLPipeline", "automatic_model_generation_default",
    ],
    "arlo_dag.tuners.auto_nodes": ["tuner_stage", "selection_stage"],
    "arlo_dag.blocks.registry": ["register_default_tuners"],
    "arlo_dag.tuners.results": ["load_tuning"],
}
# the modules exported under a short name (``arlo_dag.metrics`` as before the layout of issue 10)
_MODULES = {"metrics": "arlo_dag.blocks.metrics", "input_loaders": "arlo_dag.units.input_loaders",
            "automatic": "arlo_dag.tuners.automatic", "tuners": "arlo_dag.tuners"}

_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = [*_WHERE, "__version__"]


def __getattr__(name):
    """Import the module defining the public ``name`` on first use (PEP 562) and keep the value here."""
    module = _WHERE.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
    elif name in _MODULES:
        value = importlib.import_module(_MODULES[name])
    else:
        raise AttributeError(f"module 'arlo_dag' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__) | set(_MODULES))
