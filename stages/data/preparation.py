"""Data preparation blocks: a dataset enters, a dataset exits.

Missing values are ``NaN`` in the float columns of a :class:`arlo_dag.TabularDataSet` (and in its
Parquet form).  The imputation blocks fill the NaN of states, actions, rewards and next states; the
absorbing and last flags are never imputed, and a dataset whose flags hold NaN is refused before
any work.
"""

import numpy as np

from arlo_dag import BlockOutput, Capabilities, DataPreparation, TabularDataSet, stage
from arlo_dag.core.errors import ArloTypeError, DataSetError

__all__ = ["DataPreparationIdentity", "DataPreparationImputation", "DataPreparation1NNImputation",
           "DataPreparationMeanImputation", "identity_data_stage", "knn_imputation_stage", "mean_imputation_stage",
           "stack_for_imputation", "unstack_imputed"]

IMPUTED_COLUMNS = ("states", "actions", "rewards", "next_states")
FLAG_COLUMNS = ("absorbing", "last")


@stage(version="1")
def identity_data_stage(params, data, env, seed):
    """Pass ``data`` and ``env`` through unchanged: the one identity stage (DataPreparationIdentity's,
    and FeatureEngineeringIdentity's, which imports it)."""
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env)


class DataPreparationIdentity(DataPreparation):
    """Leave the dataset as it is; useful when jointly optimising pipelines.  No parameters.

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2), and the AbstractUnit arguments.
    """

    capabilities = Capabilities(online=False, offline=True)
    is_parametrised = False
    stage_function = staticmethod(identity_data_stage)


# -- helpers shared by the imputation stages ------------------------------------------------------------
def stack_for_imputation(data):
    """The reference's ``_transform_data_for_imputation``: one float matrix of the imputable columns.

    Args:
        data (TabularDataSet): the dataset.

    Returns:
        tuple: ``(matrix, layout)``; ``matrix`` is ``(n_samples, n_features)`` float64 with the
        current state, the action, the reward and the next state side by side; ``layout`` lists
        ``(column_name, start, stop, shape)`` so :func:`unstack_imputed` can split it back.
    """
    cols = data.columns
    blocks, layout, start = [], [], 0
    for name in IMPUTED_COLUMNS:
        arr = cols[name]
        flat = arr.reshape(len(arr), -1).astype(np.float64)
        blocks.append(flat)
        layout.append((name, start, start + flat.shape[1], arr.shape[1:]))
        start += flat.shape[1]
    return np.concatenate(blocks, axis=1), layout


def unstack_imputed(data, imputed, layout):
    """A new dataset whose NaN are replaced by ``imputed``'s values (every other value untouched).

    Columns without NaN are passed on as the same arrays; a filled column keeps its dtype.
    """
    cols = data.columns
    changed = {}
    for name, start, stop, shape in layout:
        old = cols[name]
        if not np.issubdtype(old.dtype, np.floating):
            continue  # integer columns cannot hold NaN
        mask = np.isnan(old)
        if not mask.any():
            continue
        new = old.copy()
        filled = imputed[:, start:stop].reshape((len(old),) + tuple(shape)).astype(old.dtype)
        new[mask] = filled[mask]
        changed[name] = new
    return data.copy_with(**changed) if changed else data


def check_imputable(data, block_name):
    """Raise before work when ``data`` cannot be imputed.

    Raises:
        ArloTypeError: ``data`` is not a TabularDataSet.
        DataSetError: NaN in the absorbing or last flags (flags are never imputed), or a column
            whose values are all missing (nothing to impute from).
    """
    if not isinstance(data, TabularDataSet):
        raise ArloTypeError(f"Imputation block '{block_name}' needs a TabularDataSet, got {type(data).__name__}.")
    cols = data.columns
    for name in FLAG_COLUMNS:
        arr = cols[name]
        if np.issubdtype(arr.dtype, np.floating) and np.isnan(arr).any():
            raise DataSetError(f"Imputation block '{block_name}': the '{name}' flags hold "
                               f"{int(np.isnan(arr).sum())} NaN; absorbing and last flags are never imputed, so "
                               "the dataset must have none there.")
    for name in IMPUTED_COLUMNS:
        arr = cols[name]
        if len(arr) and np.issubdtype(arr.dtype, np.floating):
            flat = arr.reshape(len(arr), -1)
            empty = np.where(np.isnan(flat).all(axis=0))[0]
            if len(empty):
                raise DataSetError(f"Imputation block '{block_name}': column '{name}' dimension(s) "
                                   f"{empty.tolist()} are missing in every sample; there is nothing to impute "
                                   "them from.")


def _has_nan(matrix):
    return bool(np.isnan(matrix).any())


@stage(version="1")
def knn_imputation_stage(params, data, env, seed):
    """Fill each NaN with the value of the nearest sample (scikit-learn ``KNNImputer``, 1 neighbour).

    Distances are NaN-Euclidean over the current state, action, reward and next state.  A dataset
    without NaN is passed through unchanged.
    """
    from sklearn.impute import KNNImputer

    check_imputable(data, params["block_obj_name"])
    matrix, layout = stack_for_imputation(data)
    if not _has_nan(matrix):
        return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env)
    imputed = KNNImputer(n_neighbors=1, keep_empty_features=True).fit_transform(matrix)
    new = unstack_imputed(data, imputed, layout)
    return BlockOutput(obj_name=params["block_obj_name"], train_data=new, env=env)


@stage(version="1")
def mean_imputation_stage(params, data, env, seed):
    """Fill each NaN with the mean of its feature over the samples where it is present.

    A dataset without NaN is passed through unchanged.
    """
    check_imputable(data, params["block_obj_name"])
    matrix, layout = stack_for_imputation(data)
    if not _has_nan(matrix):
        return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env)
    means = np.nanmean(matrix, axis=0)
    imputed = np.where(np.isnan(matrix), means[None, :], matrix)
    new = unstack_imputed(data, imputed, layout)
    return BlockOutput(obj_name=params["block_obj_name"], train_data=new, env=env)


class DataPreparationImputation(DataPreparation):
    """Common parts of the imputation blocks.  No parameters.

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2), and the AbstractUnit arguments.

    Raises (in ``learn()``, before work):
        ArloValueError: no ``train_data``.
        DataSetError: NaN in the absorbing or last flags; a dimension missing in every sample.
    """

    capabilities = Capabilities(online=False, offline=True)
    is_parametrised = False

    def _transform_data_for_imputation(self, train_data):
        """The reference's name for :func:`stack_for_imputation` (returns the matrix only)."""
        return stack_for_imputation(train_data)[0]

    def check_inputs(self, train_data, env):
        super().check_inputs(train_data, env)
        if isinstance(train_data, TabularDataSet) and len(train_data):  # empty: refused by pre_learn_check
            check_imputable(train_data, self.obj_name)


class DataPreparation1NNImputation(DataPreparationImputation):
    """Impute missing values with the nearest neighbour (scikit-learn ``KNNImputer(n_neighbors=1)``).

    Works on every space; only the float columns can hold NaN (integer Discrete actions cannot).

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2), and the AbstractUnit arguments (see
            :class:`DataPreparationImputation`).
    """

    capabilities = Capabilities(online=False, offline=True)
    stage_function = staticmethod(knn_imputation_stage)

    def _impute_data(self, train_data):
        """Impute ``train_data`` directly (no cache); returns a new TabularDataSet."""
        check_imputable(train_data, self.obj_name)
        return knn_imputation_stage(self.stage_params(), train_data, None, self.seeder).train_data


class DataPreparationMeanImputation(DataPreparationImputation):
    """Impute missing values with the mean of their feature.  Box spaces only.

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2), and the AbstractUnit arguments (see
            :class:`DataPreparationImputation`).

    Raises:
        CapabilityError: a Discrete action or observation space.
    """

    capabilities = Capabilities(online=False, offline=True, discrete_actions=False, discrete_observations=False)
    stage_function = staticmethod(mean_imputation_stage)

    def _impute_data(self, train_data):
        """Impute ``train_data`` directly (no cache); returns a new TabularDataSet."""
        check_imputable(train_data, self.obj_name)
        return mean_imputation_stage(self.stage_params(), train_data, None, self.seeder).train_data
