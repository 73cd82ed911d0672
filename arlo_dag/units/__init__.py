"""Units: the ARLO reference's values a pipeline is made of, under the blocks and the engine.

What it offers (loaded on first use, PEP 562): hyper-parameters (:class:`HyperParameter`,
:class:`Numerical`, :class:`Real`, :class:`Integer`, :class:`Categorical`), datasets
(:class:`BaseDataSet`, :class:`TabularDataSet` and their Parquet, Minari and HDF5 readers and writers),
environments (:class:`EnvSpec`, :class:`BaseEnvironment`, :class:`GymEnvironment`, the base wrappers,
the spaces :class:`Box` and :class:`Discrete`, and the helpers :func:`as_env_spec`, :func:`build_env`,
:func:`env_info`), :class:`BasePolicy` and the input loaders.  The submodules have their own ``__all__``.
"""

from arlo_dag.core.lazy_exports import lazy_face

# module -> the public names it defines (the top level, arlo_dag, offers those a pipeline file is written with)
_EXPORTS = {
    "arlo_dag.units.hyperparameter": ["HyperParameter", "Numerical", "Real", "Integer", "Categorical"],
    "arlo_dag.units.dataset": ["BaseDataSet", "TabularDataSet", "read_parquet", "write_parquet"],
    "arlo_dag.units.dataset_io": ["read_minari", "write_minari", "read_hdf5", "write_hdf5"],
    "arlo_dag.units.environment": [
        "EnvSpec", "BaseEnvironment", "BaseWrapper", "BaseObservationWrapper", "BaseActionWrapper",
        "BaseRewardWrapper", "Box", "Discrete",
    ],
    "arlo_dag.units.env_spec": ["AbstractEnvironment", "as_env_spec", "build_env", "env_info"],
    "arlo_dag.units.env_gym": ["GymEnvironment"],
    "arlo_dag.units.policy": ["BasePolicy"],
    "arlo_dag.units.input_loaders": [
        "InputLoader", "LoadSameEnv", "LoadSameTrainData", "LoadUniformSubSampleWithReplacement",
        "LoadUniformSubSampleWithReplacementAndEnv", "LoadDifferentSizeForEachBlock",
        "LoadDifferentSizeForEachBlockAndEnv",
    ],
}

__all__, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS)
