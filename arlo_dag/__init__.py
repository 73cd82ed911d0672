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

The public names load lazily (PEP 562): ``import arlo_dag`` imports only the faces' name tables (no
module that defines a name, nor torch, MushroomRL, Dask or Optuna); ``arlo_dag.X`` or
``from arlo_dag import X`` imports the module that defines ``X`` on first use.
"""

from arlo_dag import blocks as _blocks
from arlo_dag import engine as _engine
from arlo_dag import tuners as _tuners
from arlo_dag import units as _units
from arlo_dag.core.lazy_exports import lazy_face
from arlo_dag.core.version import __version__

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

# names of the faces never offered at the top level
_FACE_ONLY = {"AbstractEnvironment"}

# module -> the public names it defines: the core's, and those of the package faces minus what moved off the top
_EXPORTS = {
    "arlo_dag.core.errors": [
        "ArloError", "ArloTypeError", "ArloValueError", "HyperParameterError", "DataSetError",
        "PipelineConsistencyError", "CapabilityError", "StageError", "CacheError", "CacheEntryUnreadableError",
        "PipelineFileError", "SchedulerUnreachableError",
    ],
    "arlo_dag.core.logger": ["Logger"],
    "arlo_dag.core.unit": ["AbstractUnit", "load"],
    **{module: [name for name in names if name not in _MOVED and name not in _FACE_ONLY]
       for face in (_units, _engine, _blocks, _tuners) for module, names in face._EXPORTS.items()},
}

# submodules offered under a short name (``arlo_dag.metrics``, as before the package was split in layers)
_MODULES = {"metrics": "arlo_dag.blocks.metrics", "input_loaders": "arlo_dag.units.input_loaders",
            "automatic": "arlo_dag.tuners.automatic", "tuners": "arlo_dag.tuners"}

_NAMES, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS, moved=_MOVED, modules=_MODULES)
__all__ = [*_NAMES, "__version__"]
