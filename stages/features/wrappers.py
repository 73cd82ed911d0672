"""The observation wrappers the feature engineering blocks produce (module level, so an
:class:`arlo_dag.EnvSpec` recipe of a wrapped environment rebuilds anywhere): they only *apply* a
transformation fitted by the block's stage."""

import numpy as np

from arlo_dag import BaseObservationWrapper
from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.spaces import is_discrete, make_box

__all__ = ["SelectedStateFeaturesWrapper", "NystroemObservationWrapper", "nystroem_space"]


class SelectedStateFeaturesWrapper(BaseObservationWrapper):
    """Keep only some state variables of the wrapped environment's observations.

    Args:
        env (BaseEnvironment): the environment to wrap (a Box observation space).
        selected_state_features (list[int]): the indices kept, in this order.
        obj_name (str, 'selected_state_features_wrapper'), seeder (int, 2), and the other AbstractUnit
            arguments by keyword, passed on as ``**unit_args``.

    Raises:
        ArloTypeError: the observation space is not a Box.
        ArloValueError: an empty selection or an index outside the observation space.
    """

    def __init__(self, env, selected_state_features, obj_name="selected_state_features_wrapper", seeder=2,
                 **unit_args):
        super().__init__(env=env, obj_name=obj_name, seeder=seeder, **unit_args)
        space = env.observation_space
        if is_discrete(space) or not hasattr(space, "low"):  # not a Box (MushroomRL is not imported to ask)
            raise ArloTypeError(f"Wrapper '{obj_name}': needs a Box observation space, got {type(space).__name__}.")
        idx = [int(i) for i in selected_state_features]
        dim = int(np.prod(space.shape))
        if not idx or any(i < 0 or i >= dim for i in idx):
            raise ArloValueError(f"Wrapper '{obj_name}': 'selected_state_features' {idx} must be a non-empty list of "
                                 f"indices in [0, {dim}).")
        self.selected_state_features = idx
        low, high = np.broadcast_to(space.low, space.shape).ravel(), np.broadcast_to(space.high, space.shape).ravel()
        self.observation_space = make_box(low[idx].copy(), high[idx].copy())

    def observation(self, observation):
        return np.asarray(observation, dtype=float).ravel()[self.selected_state_features]


class NystroemObservationWrapper(BaseObservationWrapper):
    """Map observations through a fitted scikit-learn ``Nystroem`` (its ``transform`` only).

    Args:
        env (BaseEnvironment): the environment to wrap (a Box observation space).
        nystroem (sklearn.kernel_approximation.Nystroem): a fitted map.
        obj_name (str, 'nystroem_wrapper'), seeder (int, 2), and the other AbstractUnit arguments by
            keyword, passed on as ``**unit_args``.
    """

    def __init__(self, env, nystroem, obj_name="nystroem_wrapper", seeder=2, **unit_args):
        super().__init__(env=env, obj_name=obj_name, seeder=seeder, **unit_args)
        self.nystroem = nystroem
        self.observation_space = nystroem_space(nystroem)

    def observation(self, observation):
        return self.nystroem.transform(np.asarray(observation, dtype=float).reshape(1, -1))[0]


_BOUNDED_KERNELS = ("rbf", "laplacian", "chi2", "cosine")


def nystroem_space(nystroem):
    """The Box of a fitted Nystroem map's outputs.

    For kernels bounded in [-1, 1] (rbf, laplacian, chi2, cosine) each output is bounded by the
    absolute row sum of ``normalization_``; for other kernels the Box is unbounded.
    """
    n = nystroem.normalization_.shape[0]
    if nystroem.kernel in _BOUNDED_KERNELS:
        bound = np.abs(nystroem.normalization_).sum(axis=1)
        return make_box(-bound, bound)
    return make_box(-np.inf * np.ones(n), np.inf * np.ones(n))
