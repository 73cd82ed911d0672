"""TabularDataSet.dataset and observation_space are plain members: assigned in either order, an
inconsistent pair refused when used."""

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor

import stages
from arlo_dag import Box, Categorical, DataSetError, Discrete, Integer, TabularDataSet
from tests.helpers.toys import metric


def small_trees(n_iterations=2):
    return {"approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor, obj_name="a"),
            "n_iterations": Integer(hp_name="n_iterations", current_actual_value=n_iterations, obj_name="it"),
            "n_estimators": Integer(hp_name="n_estimators", current_actual_value=5, obj_name="ne")}


# -- 5: TabularDataSet.dataset and observation_space are plain members --------------------------------------

def _one_dim_dataset():
    samples = [(np.array([0.1]), np.array([1]), 0.0, np.array([0.2]), False, False) for _ in range(4)]
    return TabularDataSet(dataset=samples, observation_space=Box(low=-np.ones(1), high=np.ones(1)),
                          action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                          gamma=0.9, horizon=10, obj_name="ds")


def test_dataset_and_observation_space_may_be_assigned_in_either_order():
    ds = _one_dim_dataset()
    two_d = [(np.array([0.1, 0.3]), np.array([1]), 0.0, np.array([0.2, 0.4]), False, False) for _ in range(5)]
    ds.dataset = two_d  # the space is still 1-d: not refused yet
    ds.observation_space = Box(low=-np.ones(2), high=np.ones(2))
    assert ds.get_states().shape == (5, 2)


def test_an_inconsistent_dataset_is_refused_when_used():
    ds = _one_dim_dataset()
    ds.observation_space = Box(low=-np.ones(3), high=np.ones(3))
    with pytest.raises(DataSetError, match=r"'ds'.*shape \(1,\).*shape \(3,\)"):
        ds.get_states()
    fqi = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=small_trees(), verbosity=0)
    with pytest.raises(DataSetError, match="'fqi'.*'train_data'"):
        fqi.learn(train_data=ds, store=False)
