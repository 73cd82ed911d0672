"""Data preparation blocks (§11): a dataset enters, a dataset exits."""

from arlo_dag import BlockOutput, Capabilities, DataPreparation, stage

__all__ = ["DataPreparationIdentity", "identity_data_stage"]


@stage(version="1")
def identity_data_stage(params, data, env, seed):
    """Pass ``data`` and ``env`` through unchanged."""
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env)


class DataPreparationIdentity(DataPreparation):
    """Leave the dataset as it is (§11.2); useful when jointly optimising pipelines.  No parameters."""

    capabilities = Capabilities(online=False, offline=True)
    is_parametrised = False
    stage_function = staticmethod(identity_data_stage)

    def __init__(self, eval_metric, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3,
                 n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
