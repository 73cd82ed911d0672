"""arlo_dag: automated reinforcement learning as a cached DAG of pure stages.

The top level holds what a pipeline file is written with: the units of the ARLO reference
(hyper-parameters, datasets, environments and their spaces, the four block kinds, pipelines, metrics,
input loaders, tuners and automatic blocks), :class:`Logger` and :func:`load`, the errors a user
catches, :class:`Store`, the executors a user picks, and :func:`stage`, :class:`BlockOutput` and
:class:`Capabilities` for writing a block.  Concrete blocks and environments live in the ``stages``
package.  The machinery has its own documented faces:

- :mod:`arlo_dag.engine` — plans (``compile_plan``, ``Plan``, ``StageNode``, ``NodeSpec``, ...), run
  records, the store's defaults;
- :mod:`arlo_dag.identity` — how values and code are hashed (``hash_value``, ``register_hasher``,
  ``code_fingerprint``, ...);
- :mod:`arlo_dag.tuners` — the parts of a tuner (strategies, trial pool and ledger, tuner stages);
- :mod:`arlo_dag.units` and :mod:`arlo_dag.blocks` — helpers beside the units (``build_env``,
  ``batch_actions``, ...).

A name that moved from here to one of those faces still resolves here, with a
:class:`DeprecationWarning` naming its new home; it is not in :data:`__all__` nor ``dir(arlo_dag)``.

The public names load lazily (PEP 562): ``import arlo_dag`` imports none of its modules (nor torch,
MushroomRL, Dask or Optuna); ``arlo_dag.X`` or ``from arlo_dag import X`` imports the module that
defines ``X`` on first use.
"""

from arlo_dag.core.lazy_exports import lazy_face
from arlo_dag.core.version import __version__

# module -> the public names it defines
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
        "BaseRewardWrapper", "Box", "Discrete",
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
    "arlo_dag.engine.metric": ["Metric", "SomeSpecificMetric"],
    "arlo_dag.engine.cache": ["Store"],
    "arlo_dag.engine.writer": ["EntriesNotStoredWarning"],
    "arlo_dag.engine.executor": ["SerialExecutor", "DaskExecutor", "make_executor"],
    "arlo_dag.blocks.kinds": ["DataGeneration", "DataPreparation", "FeatureEngineering", "ModelGeneration"],
    "arlo_dag.blocks.metrics": ["DiscountedReward", "TDError", "BatchEvaluationWarning"],
    "arlo_dag.blocks.time_series": ["TimeSeriesRollingAverageDiscountedReward"],
    "arlo_dag.blocks.pipeline": ["RLPipeline", "OnlineRLPipeline", "OfflineRLPipeline"],
    "arlo_dag.tuners.base": ["Tuner"],
    "arlo_dag.tuners.optuna_tuner": ["TunerOptuna"],
    "arlo_dag.tuners.genetic": ["TunerGenetic"],
    "arlo_dag.tuners.heatmap": ["create_explanatory_heatmap"],
    "arlo_dag.tuners.results": ["load_tuning"],
    "arlo_dag.tuners.automatic": ["AutoModelGeneration", "AutoFeatureEngineering", "AutoRLPipeline"],
}

# names offered here before the top level was curated -> the face they are imported from now
_MOVED = {
    **dict.fromkeys(["Plan", "Source", "StageNode", "compile_plan", "NodeSpec", "PlanContext", "UPSTREAM",
                     "graft_specs", "RunResult", "StageRecord", "evaluation_stage", "DEFAULT_CACHE_DIR"],
                    "arlo_dag.engine"),
    **dict.fromkeys(["hash_value", "Unhashable", "register_hasher", "MemoDict", "code_fingerprint"],
                    "arlo_dag.identity"),
    **dict.fromkeys(["SAMPLERS", "TUNING_MODES", "DEFAULT_RUNS_DIR", "TrialResult", "TrialPool", "run_trial",
                     "SearchStrategy", "Candidate", "OptunaStrategy", "GeneticStrategy", "TrialLedger",
                     "tuner_stage", "selection_stage", "automatic_model_generation_default"], "arlo_dag.tuners"),
    **dict.fromkeys(["as_env_spec", "build_env", "env_info"], "arlo_dag.units"),
    **dict.fromkeys(["batch_actions", "register_default_tuners"], "arlo_dag.blocks"),
}

# submodules offered under a short name (``arlo_dag.metrics``, as before the package was split in layers)
_MODULES = {"metrics": "arlo_dag.blocks.metrics", "input_loaders": "arlo_dag.units.input_loaders",
            "automatic": "arlo_dag.tuners.automatic", "tuners": "arlo_dag.tuners"}

_NAMES, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS, moved=_MOVED, modules=_MODULES)
__all__ = [*_NAMES, "__version__"]
