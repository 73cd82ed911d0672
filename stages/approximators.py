"""Adapters that let any regressor stand behind MushroomRL's ``Regressor``.

MushroomRL passes ``input_shape`` / ``output_shape`` to every approximator whose module is not
scikit-learn's: XGBoost warns about them and CatBoost fails.  :class:`ShapeFreeRegressor` drops them.
"""

import numpy as np

__all__ = ["ShapeFreeRegressor", "approximator_spec"]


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


def approximator_spec(approximator, params):
    """``(class, params)`` for MushroomRL: sklearn classes as they are, others behind the adapter."""
    if getattr(approximator, "__module__", "").startswith("sklearn"):
        return approximator, dict(params)
    return ShapeFreeRegressor, {"model_class": approximator, **params}
