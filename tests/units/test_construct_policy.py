"""A block's construct_policy builds a BasePolicy, as in the ARLO reference."""

import numpy as np
import pytest

from arlo_dag import (
    ArloValueError,
    BasePolicy,
)
from pipelines.tune_problems import car_on_hill_metric, tunable_fqi


# -- construct_policy of a model generation block ----------------------------------------------------------------------
def test_construct_policy_builds_a_base_policy():
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter

    class Approx:
        n_actions = 2

        def predict(self, x):
            return np.tile([0.0, 1.0], (len(np.atleast_2d(x)), 1))

    block = tunable_fqi(car_on_hill_metric(1), name="fqi")
    eps = EpsGreedy(epsilon=Parameter(value=0.0))
    policy = block.construct_policy(policy=eps, regressor_type="q_regressor", approximator=Approx())
    assert isinstance(policy, BasePolicy) and policy.policy is eps and policy.regressor_type == "q_regressor"
    assert policy.obj_name == "fqi_policy" and policy.is_q_policy
    assert [int(a[0]) for a in policy.greedy_actions(np.zeros((3, 2)), np.random.default_rng(0))] == [1, 1, 1]
    with pytest.raises(ArloValueError, match="'fqi'.*regressor_type"):
        block.construct_policy(policy=eps, regressor_type="action regressor")
    with pytest.raises(ArloValueError, match="draw_action"):
        block.construct_policy(policy=object(), regressor_type="generic_regressor")
