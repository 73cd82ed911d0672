"""LQG refuses cost matrices that are not symmetric positive definite, at construction."""

import numpy as np
import pytest

from arlo_dag import ArloValueError
from stages import LQG


def _lqg(**kw):
    kw = {"Q": np.eye(2), "R": np.eye(2), **kw}
    return LQG(obj_name="lqg", A=np.eye(2), B=np.eye(2), env_noise=0.1 * np.eye(2), controller_noise=0 * np.eye(2),
               verbosity=0, **kw)


@pytest.mark.parametrize("name, matrix, what", [
    ("Q", -np.eye(2), "positive definite.*smallest eigenvalue is -1"),
    ("Q", np.diag([1.0, 0.0]), "positive definite"),  # semi-definite: a zero cost for some states
    ("R", np.array([[1.0, 0.5], [0.0, 1.0]]), "symmetric"),
    ("R", np.zeros((2, 2)), "positive definite"),
])
def test_bad_cost_matrix_is_refused_before_any_work(name, matrix, what):
    with pytest.raises(ArloValueError, match=f"LQG 'lqg': '{name}' must be .*{what}"):
        _lqg(**{name: matrix})


def test_symmetric_positive_definite_costs_are_taken():
    env = _lqg(Q=np.array([[2.0, 0.5], [0.5, 1.0]]), R=0.3 * np.eye(2))
    assert env.step(np.zeros(2))[1] <= 0
