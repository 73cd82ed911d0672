"""Feature engineering blocks (§12): a dataset and/or an environment enter, modified ones exit."""

from arlo_dag import BlockOutput, Capabilities, FeatureEngineering, stage

__all__ = ["FeatureEngineeringIdentity", "identity_features_stage"]


@stage(version="1")
def identity_features_stage(params, data, env, seed):
    """Pass ``data`` and ``env`` through unchanged."""
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env)


class FeatureEngineeringIdentity(FeatureEngineering):
    """Return the dataset and the environment as they are (§12.2).  No parameters."""

    capabilities = Capabilities(online=True, offline=True)
    is_parametrised = False
    stage_function = staticmethod(identity_features_stage)

    def __init__(self, eval_metric, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3,
                 n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)

    def _feature_engineer_env(self, old_env):
        return old_env

    def _feature_engineer_data(self, old_data):
        return old_data
