"""DataGenerationMEPOL: the entropy of the visited states grows; the block caches and swaps."""

import numpy as np
import pytest

from arlo_dag import (
    BaseEnvironment,
    Box,
    CapabilityError,
    Categorical,
    Integer,
    OfflineRLPipeline,
    Real,
    SomeSpecificMetric,
)
from arlo_dag.core.errors import ArloValueError
from stages import (
    BaseCarOnHill,
    DataGenerationMEPOL,
    DataGenerationRandomUniformPolicy,
    DataPreparationIdentity,
    FeatureEngineeringIdentity,
)
from stages.data.mepol import knn_entropy

METRIC = SomeSpecificMetric(obj_name="none")


class PointMass(BaseEnvironment):
    """A point in [-1, 1]^2 that starts at the origin and moves by 0.1 * action each step."""

    def __init__(self, obj_name="point_mass", horizon=40, gamma=0.99, seeder=2, verbosity=0):
        super().__init__(obj_name=obj_name, seeder=seeder, verbosity=verbosity)
        self.observation_space = Box(low=-np.ones(2), high=np.ones(2))
        self.action_space = Box(low=-np.ones(2), high=np.ones(2))
        self.horizon, self.gamma = horizon, gamma
        self._s = np.zeros(2)

    def reset(self, state=None):
        self._s = np.zeros(2) if state is None else np.asarray(state, dtype=float)
        return self._s.copy()

    def step(self, action):
        self._s = np.clip(self._s + 0.1 * np.clip(np.ravel(action), -1, 1), -1, 1)
        return self._s.copy(), 0.0, False, {}


def small_params(num_epochs=6, n_samples=200, **over):
    values = dict(n_samples=n_samples, train_steps=20, batch_size=200, hidden_sizes=[16, 16], k=10, num_traj=10,
                  traj_len=40, num_epochs=num_epochs, max_off_iters=10, learning_rate=0.01, kl_threshold=0.1,
                  log_std_init=-2.0)
    values.update(over)
    out = {}
    for name, value in values.items():
        if isinstance(value, list):
            out[name] = Categorical(hp_name=name, current_actual_value=value, obj_name=name)
        elif isinstance(value, float):
            out[name] = Real(hp_name=name, current_actual_value=value, obj_name=name)
        else:
            out[name] = Integer(hp_name=name, current_actual_value=value, obj_name=name)
    return out


def mepol_block(name="mepol", **over):
    return DataGenerationMEPOL(eval_metric=METRIC, obj_name=name, seeder=1, algo_params=small_params(**over))


def statuses(unit):
    return [r.status for r in unit.last_run.records]


@pytest.fixture(scope="module")
def learnt():
    return mepol_block().learn(env=PointMass(), store=False)


def test_entropy_grows_over_epochs(learnt):
    history = learnt.extras["mepol_history"]
    # a narrow initial policy (log_std -2) visits a small blob; after 6 epochs the k-NN entropy
    # of the states it visits (fresh trajectories, same seeds) is clearly higher
    assert history["final_full_entropy"] > history["initial_full_entropy"] + 0.5
    assert history["entropy"][-1] > history["entropy"][0] + 0.5
    assert all(kl <= 0.1 + 1e-9 for kl in history["kl"])  # the trust region holds
    assert len(history["entropy"]) == 6


def test_dataset_is_extracted_with_the_learnt_policy(learnt):
    data = learnt.train_data
    assert len(data) == 200
    assert data.get_states().shape == (200, 2) and data.get_actions().shape == (200, 2)
    assert np.all(np.abs(data.get_actions()) <= 1.0)
    # the learnt policy explores more than the initial, near-zero-mean one: compare with a
    # dataset collected by the untrained policy (0 epochs)
    untrained = mepol_block(num_epochs=0).learn(env=PointMass(), store=False).train_data
    assert knn_entropy(data.get_next_states(), 4) > knn_entropy(untrained.get_next_states(), 4)


def test_zero_mean_start_centres_the_policy():
    out = mepol_block(num_epochs=0, n_samples=50, train_steps=100).learn(env=PointMass(), store=False)
    policy = out.extras["mepol_policy"]
    policy.deterministic = True
    means = np.array([policy.draw_action(s) for s in np.random.default_rng(0).uniform(-1, 1, (20, 2))])
    assert np.abs(means).max() < 0.2


def test_parallel_extraction_over_n_jobs():
    block = DataGenerationMEPOL(eval_metric=METRIC, obj_name="m", seeder=1, n_jobs=2, job_type="thread",
                                algo_params=small_params(num_epochs=1, n_samples=120))
    data = block.learn(env=PointMass(), store=False).train_data
    assert len(data) == 120
    assert data.get_episode_terminals()[59] == 1.0  # each job's part ends an episode


def test_knn_entropy_of_uniform_square():
    pts = np.random.default_rng(0).uniform(0, 2, size=(3000, 2))
    assert abs(knn_entropy(pts, 4) - np.log(4.0)) < 0.1


def test_missing_params_take_reference_defaults():
    block = DataGenerationMEPOL(eval_metric=METRIC, obj_name="m",
                                algo_params={"num_epochs": Integer(hp_name="num_epochs", current_actual_value=3,
                                                                   obj_name="e")})
    params = block.get_params()
    assert params["num_epochs"].current_actual_value == 3
    assert params["k"].current_actual_value == 30
    assert params["traj_len"].current_actual_value == 500
    assert params["hidden_sizes"].current_actual_value == [300, 300]


# -- bad input, before work --------------------------------------------------------------------------------------
def test_discrete_env_is_refused():
    with pytest.raises(CapabilityError, match="Discrete action"):
        mepol_block().learn(env=BaseCarOnHill(obj_name="car", verbosity=0), store=False)


def test_bad_state_filter_is_refused():
    with pytest.raises(ArloValueError, match="state_filter"):
        block = mepol_block()
        params = block.get_params()
        params["state_filter"] = Categorical(hp_name="state_filter", current_actual_value=[0, 5], obj_name="f")
        block.set_params(params)
        block.learn(env=PointMass(), store=False)


# -- store ---------------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_round_trip_and_swap_reuse(store):
    first = mepol_block(num_epochs=1, n_samples=100)
    out = first.learn(env=PointMass(), store=store)
    again = mepol_block(num_epochs=1, n_samples=100)
    out2 = again.learn(env=PointMass(), store=store)
    assert statuses(again) == ["hit"]
    assert out2.train_data == out.train_data

    def pipeline(gen, fe_name="fe"):
        blocks = [gen, DataPreparationIdentity(METRIC, "prep"), FeatureEngineeringIdentity(METRIC, fe_name)]
        return OfflineRLPipeline(list_of_block_objects=blocks, eval_metric=METRIC, obj_name="pipe")

    base = pipeline(mepol_block(num_epochs=1, n_samples=100))
    base.learn(env=PointMass(), store=store, progress=False)
    assert statuses(base)[0] == "hit"  # the standalone run above is the same stage
    # swap the data generation block: everything downstream reruns
    swapped = pipeline(DataGenerationRandomUniformPolicy(
        eval_metric=METRIC, obj_name="mepol",
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=100, obj_name="n")}))
    swapped.learn(env=PointMass(), store=store, progress=False)
    assert statuses(swapped) == ["miss", "miss", "miss"]
    # swap a downstream block: the MEPOL stage is reused
    downstream = pipeline(mepol_block(num_epochs=1, n_samples=100), fe_name="fe2")
    downstream.learn(env=PointMass(), store=store, progress=False)
    assert statuses(downstream) == ["hit", "hit", "miss"]
