"""FSCMI's ordered_features, after the block's own learn and after a pipeline's learn."""

import numpy as np

import stages
from arlo_dag import Box, Discrete, Integer, OfflineRLPipeline, Real, TabularDataSet
from tests.helpers.toys import metric

# -- 4: FSCMI's ordered_features ----------------------------------------------------------------------------

def test_fscmi_ordered_features_after_learn():
    rng = np.random.default_rng(0)
    n = 300
    states = rng.uniform(-1, 1, size=(n, 3))
    actions = rng.integers(0, 2, size=(n, 1))
    next_states = states.copy()
    next_states[:, 0] = np.clip(states[:, 0] + 0.1 * (2 * actions[:, 0] - 1), -1, 1)
    next_states[:, 1:] = rng.uniform(-1, 1, size=(n, 2))  # noise
    rewards = next_states[:, 0]
    data = TabularDataSet.from_arrays(states, actions, rewards, next_states, np.zeros(n), np.zeros(n),
                                      observation_space=Box(low=-np.ones(3), high=np.ones(3)),
                                      action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                                      gamma=0.9, horizon=10, obj_name="d")
    fe = stages.FeatureEngineeringFSCMI(metric(), "fscmi", verbosity=0, algo_params={
        "threshold": Real(hp_name="threshold", current_actual_value=0.05, obj_name="t"),
        "k": Integer(hp_name="k", current_actual_value=5, obj_name="k")})
    assert fe.ordered_features is None
    out = fe.learn(train_data=data, store=False)
    assert fe.ordered_features == list(out.extras["selection_order"])
    assert fe.ordered_features and fe.ordered_features[0] == 0  # the variable that drives reward and dynamics


def test_fscmi_ordered_features_after_a_pipeline_learn():
    rng = np.random.default_rng(1)
    n = 300
    states = rng.uniform(-1, 1, size=(n, 3))
    actions = rng.integers(0, 2, size=(n, 1))
    next_states = rng.uniform(-1, 1, size=(n, 3))
    next_states[:, 0] = np.clip(states[:, 0] + 0.1 * (2 * actions[:, 0] - 1), -1, 1)
    data = TabularDataSet.from_arrays(states, actions, next_states[:, 0], next_states, np.zeros(n), np.zeros(n),
                                      observation_space=Box(low=-np.ones(3), high=np.ones(3)),
                                      action_space=Discrete(2), discrete_actions=True, discrete_observations=False,
                                      gamma=0.9, horizon=10, obj_name="d")
    fe = stages.FeatureEngineeringFSCMI(metric(), "fscmi", verbosity=0)
    pipe = OfflineRLPipeline(list_of_block_objects=[fe], eval_metric=metric(), obj_name="fe_pipe", verbosity=0)
    out = pipe.learn(train_data=data, store=False, progress=False)
    assert pipe.list_of_block_objects[0].ordered_features == list(out.extras["selection_order"])
    assert pipe.list_of_block_objects[0].ordered_features[0] == 0
