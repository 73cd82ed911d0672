"""Adapters that let any regressor stand behind MushroomRL's ``Regressor``.

MushroomRL passes ``input_shape`` / ``output_shape`` to every approximator whose module is not
scikit-learn's: XGBoost warns about them and CatBoost fails.  :class:`ShapeFreeRegressor` drops them.
"""

import numpy as np

__all__ = ["ShapeFreeRegressor", "MultiOutputQRegressor", "approximator_spec", "FeaturesApproximator", "build_features", "BASIS_TYPES"]


class ShapeFreeRegressor:
    """Build ``model_class(**params)``, ignoring the shapes MushroomRL passes.

    Args:
        model_class (type): a regressor class with ``fit`` / ``predict``.
        input_shape, output_shape, n_actions: ignored.
        **params: passed to ``model_class``.
    """

    def __init__(self, model_class, input_shape=None, output_shape=None, n_actions=None, **params):
        self.model_class = model_class
        self.params = params
        self.model = model_class(**params)
        self._multi = output_shape is not None and int(np.prod(output_shape)) > 1

    def fit(self, x, y, **fit_params):
        self.model.fit(x, y, **fit_params)

    def predict(self, x, **predict_params):
        return np.asarray(self.model.predict(x, **predict_params))


class MultiOutputQRegressor:
    """One multi-output regressor for the Q-values of every action ('q_regressor' with any regressor).

    MushroomRL's ``QRegressor`` calls ``model.fit(state, action, q)``, which only torch-style models
    understand.  This adapter takes that call: the regression targets are the model's current
    predictions for every action (zeros before the first fit), with the taken action's entry
    replaced by ``q``; then it fits ``model_class(**params)`` on ``(state, targets)``.  The model
    must support multi-output regression (scikit-learn's trees and forests do; XGBoost >= 2 too).

    Args:
        model_class (type): the regressor class.
        output_shape (tuple): ``(n_actions,)``.
        input_shape, n_actions: ignored.
        **params: passed to ``model_class``.
    """

    def __init__(self, model_class, input_shape=None, output_shape=None, n_actions=None, **params):
        self.model_class = model_class
        self.params = params
        self.n_outputs = int(np.prod(output_shape)) if output_shape is not None else int(n_actions)
        self.model = model_class(**params)
        self._fitted = False

    def fit(self, x, action, q, **fit_params):
        x = np.asarray(x)
        a = np.asarray(action).reshape(len(x), -1)[:, 0].astype(int)
        y = self.predict(x).copy() if self._fitted else np.zeros((len(x), self.n_outputs))
        y[np.arange(len(x)), a] = np.asarray(q, dtype=float).ravel()
        self.model.fit(x, y, **fit_params)
        self._fitted = True

    def predict(self, x, **predict_params):
        x = np.asarray(x)
        if not self._fitted:
            return np.zeros((len(x), self.n_outputs))
        return np.asarray(self.model.predict(x, **predict_params)).reshape(len(x), self.n_outputs)


def approximator_spec(approximator, params, regressor_type="action_regressor"):
    """``(class, params)`` for MushroomRL's ``Regressor``.

    'q_regressor': :class:`MultiOutputQRegressor` around ``approximator``; otherwise scikit-learn
    classes as they are and others behind :class:`ShapeFreeRegressor`.
    """
    if regressor_type == "q_regressor" and not getattr(approximator, "__module__", "").startswith("torch"):
        return MultiOutputQRegressor, {"model_class": approximator, **params}
    if getattr(approximator, "__module__", "").startswith("sklearn"):
        return approximator, dict(params)
    return ShapeFreeRegressor, {"model_class": approximator, **params}


class FeaturesApproximator:
    """A Q-function on raw states: ``approximator.predict(features(state))``.

    MushroomRL's LSPI learns a linear approximator on features ``phi(s)`` and applies ``phi`` in
    the agent, not in the policy; this wrapper carries ``phi`` with the approximator, so the policy
    and the batch metrics work on raw states.

    Args:
        features: a MushroomRL ``Features`` object (``features(states)`` on one or many states).
        approximator: the fitted approximator on the features (``predict`` and ``n_actions``).
    """

    def __init__(self, features, approximator):
        self.features = features
        self.approximator = approximator

    @property
    def n_actions(self):
        return self.approximator.n_actions

    def predict(self, x, *args, **predict_params):
        return self.approximator.predict(self.features(np.asarray(x, dtype=float)), *args, **predict_params)


BASIS_TYPES = ("gaussian_rbf", "polynomial", "tiles", "identity")


def build_features(basis, n_basis_per_dim, low, high, discrete_n=None):
    """MushroomRL ``Features`` for LSPI on a state space bounded by ``low`` / ``high``.

    Args:
        basis (str): 'gaussian_rbf' (``n_basis_per_dim`` centres per dimension on a uniform grid,
            plus a constant), 'polynomial' (all monomials up to degree ``n_basis_per_dim`` on the
            state normalised to [-1, 1]), 'tiles' (one tiling of ``n_basis_per_dim`` tiles per
            dimension) or 'identity' (the raw state plus a constant).
        n_basis_per_dim (int): see ``basis``.
        low, high (array): the bounds of the states the features must cover.
        discrete_n (int, None): for a Discrete observation space of ``n`` values: one-hot features
            (``basis`` is then ignored).

    Returns:
        (features, size): the Features object and its number of features.

    Raises:
        ValueError: an unknown ``basis`` or ``n_basis_per_dim`` < 1.
    """
    from mushroom_rl.features import Features
    from mushroom_rl.features.basis import GaussianRBF, PolynomialBasis
    from mushroom_rl.features.tiles import Tiles

    if discrete_n is not None:
        tilings = [Tiles(x_range=[[-0.5, discrete_n - 0.5]], n_tiles=[int(discrete_n)])]
        return Features(tilings=tilings), int(discrete_n)
    if basis not in BASIS_TYPES:
        raise ValueError(f"unknown basis {basis!r}; expected one of {BASIS_TYPES}")
    n = int(n_basis_per_dim)
    if n < 1:
        raise ValueError(f"'n_basis_per_dim' must be >= 1, got {n}")
    low, high = np.asarray(low, dtype=float).ravel(), np.asarray(high, dtype=float).ravel()
    high = np.where(high > low, high, low + 1.0)
    d = len(low)
    if basis == "gaussian_rbf":
        basis_list = [PolynomialBasis()] + GaussianRBF.generate([n] * d, low, high)
    elif basis == "polynomial":
        basis_list = PolynomialBasis.generate(n, d, low=low, high=high)
    elif basis == "identity":
        basis_list = [PolynomialBasis()] + [PolynomialBasis(dimensions=[i], degrees=[1]) for i in range(d)]
    else:
        tilings = Tiles.generate(1, [n] * d, low, high)
        return Features(tilings=tilings), int(n ** d)
    return Features(basis_list=basis_list), len(basis_list)
