"""The fast Q-values of scikit-learn forests in an action regressor (arlo_dag.units.forest_predict) are
bitwise what the approximator itself predicts, and anything else falls back to it."""

import numpy as np
import pytest
from mushroom_rl.approximators import Regressor
from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor
from sklearn.linear_model import LinearRegression

from arlo_dag.units.forest_predict import forest_q_values
from arlo_dag.units.policy import BasePolicy

RNG = np.random.default_rng(0)
X = RNG.uniform(-1, 1, size=(400, 2))
A = RNG.integers(3, size=(400, 1))
Y = np.sin(3 * X[:, 0]) + A[:, 0] * X[:, 1] + RNG.normal(0, 0.1, 400)


class ShiftedForest(ExtraTreesRegressor):
    def predict(self, X):
        return super().predict(X) + 1.0


def shifted(reg):
    reg._impl.model[1].__class__ = ShiftedForest
    return reg


def action_regressor(model_cls, **params):
    reg = Regressor(model_cls, input_shape=(2,), output_shape=(1,), n_actions=3, **params)
    reg.fit(X, A, Y)
    return reg


@pytest.mark.parametrize("model_cls", [ExtraTreesRegressor, RandomForestRegressor])
@pytest.mark.parametrize("n_states", [1, 7, 300])
def test_bitwise_equal_to_the_approximators_own_predict(model_cls, n_states):
    reg = action_regressor(model_cls, n_estimators=9, min_samples_leaf=2, random_state=0)
    states = RNG.uniform(-1.2, 1.2, size=(n_states, 2))
    fast = forest_q_values(reg, states)
    assert fast is not None and fast.shape == (n_states, 3)
    assert np.array_equal(fast, reg.predict(states))
    policy = BasePolicy(policy=object.__new__(type("P", (), {"draw_action": lambda s, x: 0})),
                        regressor_type="action_regressor", approximator=reg, verbosity=0)
    assert np.array_equal(policy.predict_q(states), reg.predict(states).reshape(n_states, -1))


@pytest.mark.parametrize("make, states", [
    (lambda: action_regressor(ExtraTreesRegressor, n_estimators=3, n_jobs=2), X[:5]),  # trees summed in thread order
    (lambda: action_regressor(LinearRegression), X[:5]),  # not a forest
    (lambda: action_regressor(ExtraTreesRegressor, n_estimators=3), np.array([[0.1, np.nan]])),  # NaN
    (lambda: action_regressor(ExtraTreesRegressor, n_estimators=3), np.zeros((2, 3))),  # wrong width: sklearn's error
    (lambda: Regressor(ExtraTreesRegressor, input_shape=(2,), output_shape=(3,), n_estimators=3), X[:5]),  # q_regressor
    (lambda: shifted(action_regressor(ExtraTreesRegressor, n_estimators=3)), X[:5]),  # its own predict
])
def test_anything_else_falls_back_to_the_approximator(make, states):
    assert forest_q_values(make(), states) is None
