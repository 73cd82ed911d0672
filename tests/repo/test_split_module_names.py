"""Modules that were split into smaller ones keep every public name where it was."""

import pytest

# -- the splits keep every public name where it was ------------------------------------------------------
_OLD_NAMES = {
    "arlo_dag.units.environment": ["EnvSpec", "BaseEnvironment", "BaseWrapper", "BaseObservationWrapper",
                                   "BaseActionWrapper", "BaseRewardWrapper", "as_env_spec", "build_env", "env_info",
                                   "Box", "Discrete"],
    "stages.environments.mujoco": ["BaseMujoco", "BaseHalfCheetah", "BaseAnt", "BaseHopper", "BaseHumanoid", "BaseSwimmer",
                      "BaseWalker2d", "MUJOCO_ENVIRONMENTS", "to_mushroom_space"],
    "stages.data.mepol": ["DataGenerationMEPOL", "GaussianPolicy", "MEPOLPolicy", "mepol_stage", "run_mepol",
                     "knn_entropy", "collect_particles"],
    "stages.offline.model_generation_offline": [
        "ModelGenerationMushroomOffline", "ModelGenerationMushroomOfflineFQI", "ModelGenerationMushroomOfflineDoubleFQI",
        "ModelGenerationMushroomOfflineLSPI", "fqi_stage", "double_fqi_stage", "lspi_stage", "q_approximator_params",
        "seed_global_generators", "check_regressor_class", "check_estimator_keywords", "estimator_arguments"],
    "arlo_dag.units.hyperparameter": ["HyperParameter", "Numerical", "Real", "Integer", "Categorical"],
}


@pytest.mark.parametrize("module", sorted(_OLD_NAMES))
def test_split_modules_keep_their_public_names(module):
    import importlib

    mod = importlib.import_module(module)
    assert set(_OLD_NAMES[module]) <= set(mod.__all__)
    assert all(hasattr(mod, name) for name in _OLD_NAMES[module])
    if module.startswith("stages."):
        import stages

        assert all(getattr(stages, n) is getattr(mod, n) for n in _OLD_NAMES[module]
                   if n in stages.__all__)
