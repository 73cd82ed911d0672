"""Q-values of a MushroomRL action regressor of scikit-learn forests, without joblib's per-call cost.

A batch evaluation (``DiscountedReward(batch=True)``, the grid metric) asks the Q-function of a few
states at each step.  scikit-learn's ``ForestRegressor.predict`` then spends most of its time outside
the trees: validating the input and setting up a joblib ``Parallel`` over the trees, ~1.5 ms per call
for 20 trees against ~0.25 ms for the trees themselves.  :func:`forest_q_values` computes the same
numbers the way scikit-learn does with one job (the input as C-contiguous float32, each tree's
``predict(check_input=False)`` added in order into a float64 sum, divided by the number of trees:
bitwise equal, tested) and MushroomRL's ``ActionRegressor.predict`` assembles them (one column per
action).  Anything else — another approximator, a forest with ``n_jobs`` > 1 (scikit-learn would add
the trees in thread order), an input it would refuse or that holds NaN — returns None: the caller
then asks the approximator itself.  Nothing is imported here: the classes are looked up among the
modules already loaded.
"""

import sys
from typing import Any

import numpy as np

__all__ = ["forest_q_values"]


def _loaded_class(module, name):
    mod = sys.modules.get(module)
    return getattr(mod, name, None) if mod is not None else None


def _single_job_forest(model, n_features):
    """True for a fitted scikit-learn forest regressor that predicts one output with one job, whose own
    ``predict`` and its trees' are scikit-learn's (a subclass that overrides either is asked itself)."""
    forest_cls = _loaded_class("sklearn.ensemble._forest", "ForestRegressor")
    tree_cls = _loaded_class("sklearn.tree._classes", "BaseDecisionTree")
    if forest_cls is None or tree_cls is None or not isinstance(model, forest_cls):
        return False
    if type(model).predict is not forest_cls.predict:
        return False
    trees: Any = getattr(model, "estimators_", None)
    return (getattr(model, "n_jobs", None) in (None, 1) and getattr(model, "n_outputs_", None) == 1
            and getattr(model, "n_features_in_", None) == n_features and bool(trees)
            and all(type(t).predict is tree_cls.predict for t in trees))


def _forest_predict(forest, x32):
    out = np.zeros(x32.shape[0], dtype=np.float64)
    for tree in forest.estimators_:
        out += tree.predict(x32, check_input=False)
    out /= len(forest.estimators_)
    return out


def forest_q_values(approximator: Any, states: np.ndarray) -> np.ndarray | None:
    """``(n_states, n_actions)`` Q-values of ``states`` (a 2-d float array), or None (see the module docstring).

    Args:
        approximator: a MushroomRL ``Regressor`` (the policy's Q-function).
        states (numpy.ndarray): one state per row.
    """
    action_regressor = _loaded_class("mushroom_rl.approximators._implementations.action_regressor",
                                     "ActionRegressor")
    impl: Any = getattr(approximator, "_impl", None)
    if action_regressor is None or type(impl) is not action_regressor:
        return None
    if states.ndim != 2 or not np.isfinite(states).all():
        return None
    forests = impl.model  # one scikit-learn model per action, called as model.predict(states)
    if len(forests) != impl._n_actions or not all(_single_job_forest(f, states.shape[1]) for f in forests):
        return None
    x32 = np.ascontiguousarray(states, dtype=np.float32)
    q = np.zeros((states.shape[0], len(forests)))
    for i, forest in enumerate(forests):
        q[:, i] = _forest_predict(forest, x32)
    return q
