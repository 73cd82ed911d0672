"""The four kinds of pipeline block (§10-13): DataGeneration, DataPreparation, FeatureEngineering,
ModelGeneration.  Each fixes which inputs it needs; concrete blocks live in the ``stages`` package."""

from .block import Block, Capabilities
from .errors import ArloValueError
from .policy import REGRESSOR_TYPES

__all__ = ["DataGeneration", "DataPreparation", "FeatureEngineering", "ModelGeneration", "BLOCK_KINDS",
           "kind_of"]


class DataGeneration(Block):
    """An environment enters, a dataset exits (§10.1).  Offline pipelines only; needs ``env``."""

    capabilities = Capabilities(online=False, offline=True)

    def __init__(self, eval_metric, obj_name, seeder=2, algo_params=None, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.set_params(self.default_algo_params() if algo_params is None else algo_params)

    def default_algo_params(self):
        return {}

    def check_inputs(self, train_data, env):
        if env is None:
            raise ArloValueError(f"DataGeneration block '{self.obj_name}' needs an 'env' and got None.")


class DataPreparation(Block):
    """A dataset enters, a dataset exits (§11.1).  Offline pipelines only; needs ``train_data``."""

    capabilities = Capabilities(online=False, offline=True)

    def __init__(self, eval_metric, obj_name, seeder=2, algo_params=None, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.set_params(self.default_algo_params() if algo_params is None else algo_params)

    def default_algo_params(self):
        return {}

    def check_inputs(self, train_data, env):
        if train_data is None:
            raise ArloValueError(f"DataPreparation block '{self.obj_name}' needs 'train_data' and got None.")


class FeatureEngineering(Block):
    """A dataset and/or an environment enter, modified ones exit (§12.1).

    Online it needs ``env``; offline it needs ``train_data``.
    """

    capabilities = Capabilities(online=True, offline=True)

    def __init__(self, eval_metric, obj_name, seeder=2, algo_params=None, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.set_params(self.default_algo_params() if algo_params is None else algo_params)

    def default_algo_params(self):
        return {}

    def _select_current_actual_value_from_hp_classes(self, params_objects_dict):
        return {k: v.current_actual_value for k, v in params_objects_dict.items()}

    def check_inputs(self, train_data, env):
        if self.pipeline_type == "online" and env is None:
            raise ArloValueError(f"FeatureEngineering block '{self.obj_name}' in an online pipeline needs an 'env'.")
        if self.pipeline_type == "offline" and train_data is None:
            raise ArloValueError(f"FeatureEngineering block '{self.obj_name}' in an offline pipeline needs "
                                 "'train_data'.")


class ModelGeneration(Block):
    """A dataset and/or an environment enter, a policy exits (§13.1).

    The MDP information comes from the upstream stage's output (no two-step initialisation for the
    user to call).  Offline it needs ``train_data``, online an ``env``.

    Args:
        regressor_type (str, 'action_regressor'): 'action_regressor', 'q_regressor' or
            'generic_regressor'.

    Raises:
        ArloValueError: on an unknown ``regressor_type``.
    """

    def __init__(self, eval_metric, obj_name, regressor_type="action_regressor", seeder=2, algo_params=None,
                 log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        if regressor_type not in REGRESSOR_TYPES:
            raise ArloValueError(f"ModelGeneration block '{obj_name}': 'regressor_type' must be one of "
                                 f"{REGRESSOR_TYPES}, got {regressor_type!r}.")
        self.regressor_type = regressor_type
        self.set_params(self.default_algo_params() if algo_params is None else algo_params)

    def default_algo_params(self):
        return {}

    def stage_settings(self):
        return {**super().stage_settings(), "block_regressor_type": self.regressor_type}

    def _walk_dict_to_flatten_it(self, structured_dict, dict_to_fill):
        for key, value in structured_dict.items():
            if isinstance(value, dict):
                self._walk_dict_to_flatten_it(value, dict_to_fill)
            else:
                dict_to_fill[key] = value
        return dict_to_fill

    def _select_current_actual_value_from_hp_classes(self, params_structured_dict):
        flat = self._walk_dict_to_flatten_it(params_structured_dict, {})
        return {k: v.current_actual_value for k, v in flat.items()}

    def check_inputs(self, train_data, env):
        if self.pipeline_type == "offline" and train_data is None:
            raise ArloValueError(f"ModelGeneration block '{self.obj_name}' in an offline pipeline needs 'train_data'.")
        if self.pipeline_type == "online" and env is None:
            raise ArloValueError(f"ModelGeneration block '{self.obj_name}' in an online pipeline needs an 'env'.")

    def _evaluation_metric(self):
        from .metrics import SomeSpecificMetric

        return None if isinstance(self.eval_metric, SomeSpecificMetric) else self.eval_metric


BLOCK_KINDS = (DataGeneration, DataPreparation, FeatureEngineering, ModelGeneration)


def kind_of(block):
    """The kind class (one of BLOCK_KINDS) a block belongs to, or None."""
    for kind in BLOCK_KINDS:
        if isinstance(block, kind):
            return kind
    return None
