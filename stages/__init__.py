"""The block library of arlo_dag: environments and data generation, data preparation, feature
engineering and model generation blocks, importable by their reference names.

Names load on first use (PEP 562): ``from stages import BaseCarOnHill`` imports ``stages.environments.classic``
(and MushroomRL) only; ``import stages`` alone imports none of MushroomRL, torch, gymnasium/mujoco,
scikit-learn, XGBoost or CatBoost.  ``stages.<submodule>`` imports that submodule.  Importing the
package registers the default tuners of the reference with :mod:`arlo_dag.blocks.registry` (their
blocks are looked up when a default tuner is built).
"""

import importlib

from . import default_tuners  # noqa: F401  (registers the reference's default tuners with arlo_dag.blocks.registry)
from ._submodules import submodule_getattr

# submodule -> the public names it defines (what ``from stages import *`` gives); tests/repo/test_import_weight.py
# checks that this table and the submodules' own ``__all__`` agree
_NAMES = {
    "environments.classic": ("BaseGridWorld", "BaseCarOnHill", "BaseCartPole", "BaseInvertedPendulum", "LQG"),
    "environments.mujoco_base": ("BaseMujoco", "to_mushroom_space", "mujoco_init_args", "MUJOCO_ENVIRONMENTS"),
    "environments.mujoco_envs": ("BaseHalfCheetah", "BaseAnt", "BaseHopper", "BaseHumanoid", "BaseSwimmer", "BaseWalker2d"),
    "data.generation": ("DataGenerationRandomUniformPolicy", "generate_samples", "observation_row",
                        "random_uniform_policy_stage"),
    "data.mepol": ("DataGenerationMEPOL", "mepol_stage"),
    "data.mepol_policy": ("GaussianPolicy", "MEPOLPolicy"),
    "data.mepol_algorithm": ("run_mepol", "knn_entropy", "collect_particles"),
    "data.preparation": ("DataPreparationIdentity", "DataPreparationImputation", "DataPreparation1NNImputation",
                         "DataPreparationMeanImputation", "identity_data_stage", "knn_imputation_stage",
                         "mean_imputation_stage", "stack_for_imputation", "unstack_imputed"),
    "features.engineering": ("FeatureEngineeringIdentity", "FeatureEngineeringFitted", "FeatureEngineeringRFS",
                            "FeatureEngineeringFSCMI", "FeatureEngineeringNystroemMap", "rfs_stage", "fscmi_stage",
                            "nystroem_stage"),
    "features.wrappers": ("SelectedStateFeaturesWrapper", "NystroemObservationWrapper"),
    "offline.base": ("ModelGenerationMushroomOffline", "q_approximator_params", "seed_global_generators"),
    "offline.fqi": ("ModelGenerationMushroomOfflineFQI", "ModelGenerationMushroomOfflineDoubleFQI", "fqi_stage",
                    "double_fqi_stage", "check_regressor_class", "check_estimator_keywords", "estimator_arguments"),
    "offline.lspi": ("ModelGenerationMushroomOfflineLSPI", "lspi_stage"),
    "online.base": ("ModelGenerationMushroomOnline", "online_evaluation_stage", "plot_dict_of_evals",
                      "scores_policies"),
    "online.loop": ("AgentBundle", "EvaluationPoint", "run_online_training", "loop_params", "check_loop_params",
                    "output_policy", "NonFiniteTransition"),
    "online.dqn": ("ModelGenerationMushroomOnlineDQN", "dqn_stage", "build_dqn"),
    "online.ac": ("ModelGenerationMushroomOnlineAC", "ModelGenerationMushroomOnlinePPO",
                  "ModelGenerationMushroomOnlineSAC", "ModelGenerationMushroomOnlineDDPG", "ppo_stage", "sac_stage",
                  "ddpg_stage", "build_ppo", "build_sac", "build_ddpg"),
    "online.gpomdp": ("ModelGenerationMushroomOnlineGPOMDP", "AffineStd", "gpomdp_stage", "build_gpomdp",
                      "optimizer_keywords", "GPOMDP_OWN_KEYS"),
    "common.networks": ("DQNNetwork", "ActorNetwork", "CriticNetwork", "TorchPredictor", "PREDICTOR_OUTPUTS"),
    "metrics": ("GridStartsDiscountedReward", "grid_of_states"),
}
# the metrics live in arlo_dag; the reference names them as importable from ``stages`` too
_ARLO_NAMES = {"DiscountedReward": "arlo_dag.blocks.metrics", "TDError": "arlo_dag.blocks.metrics",
               "TimeSeriesRollingAverageDiscountedReward": "arlo_dag.blocks.time_series",
               "SomeSpecificMetric": "arlo_dag.engine.metric"}
_WHERE = {name: f"{__name__}.{module}" for module, names in _NAMES.items() for name in names}
_WHERE.update(_ARLO_NAMES)

__all__ = [*_WHERE]
_submodule = submodule_getattr(__name__)


def __getattr__(name):
    """A public name of the library (its module imported now), or a submodule ``stages.<name>`` (PEP 562).

    Raises:
        AttributeError: ``name`` is neither.
    """
    where = _WHERE.get(name)
    if where is not None:
        return getattr(importlib.import_module(where), name)
    return _submodule(name)


def __dir__():
    return sorted({*globals(), *__all__})
