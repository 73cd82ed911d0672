"""GridStartsDiscountedReward: the 289-start CarOnHill evaluation of Ernst et al. (2005)."""

import numpy as np
import pytest

from arlo_dag import (
    ArloTypeError,
    ArloValueError,
    BasePolicy,
    BlockOutput,
    Integer,
    OfflineRLPipeline,
    SomeSpecificMetric,
)
from stages import (
    LQG,
    BaseCarOnHill,
    DataGenerationRandomUniformPolicy,
    GridStartsDiscountedReward,
    ModelGenerationMushroomOfflineFQI,
)
from tests.conftest import small_fqi_params


class RandomPolicy:
    def __init__(self, seed=0):
        self.rng = np.random.default_rng(seed)

    def draw_action(self, state):
        return np.array([self.rng.integers(2)])


def none():
    return SomeSpecificMetric("none", verbosity=0)


def data_block(n):
    return DataGenerationRandomUniformPolicy(eval_metric=none(), obj_name="gen", verbosity=0, algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=n, obj_name="n")})


def fqi_block(metric=None):
    return ModelGenerationMushroomOfflineFQI(eval_metric=metric or none(), obj_name="fqi", verbosity=0,
                                             algo_params=small_fqi_params(n_estimators=10, n_iterations=10))


@pytest.fixture(scope="module")
def env():
    return BaseCarOnHill(obj_name="car_on_hill", verbosity=0)


@pytest.fixture(scope="module")
def fitted(env):
    data = data_block(3000).learn(env=env, store=False).train_data
    return fqi_block().learn(train_data=data, store=False)


def rollout(policy, env, start):
    """A plain one-episode reference: reset(start), draw_action each step, discounted return."""
    e = BaseCarOnHill(obj_name="ref", verbosity=0)
    state, total, discount = e.reset(np.array(start, dtype=float)), 0.0, 1.0
    for _ in range(e.horizon):
        state, reward, absorbing, _ = e.step(policy.draw_action(np.asarray(state)))
        total += discount * reward
        discount *= e.gamma
        if absorbing:
            break
    return total


def test_the_grid_is_ernsts_289_starts_in_mushroom_order():
    m = GridStartsDiscountedReward("grid", verbosity=0)
    starts = m.starting_states()
    assert m.n_starts == 289 and starts.shape == (289, 2)
    expected = np.array([[0.125 * i, 0.375 * j] for i in range(-8, 9) for j in range(-8, 9)])
    np.testing.assert_allclose(starts, expected, atol=1e-12)


@pytest.mark.slow
def test_fqi_scores_differently_from_random_and_every_start_is_scored(env, fitted):
    m = GridStartsDiscountedReward("grid", verbosity=0)
    fqi_score = m.evaluate(fitted, env=env)
    assert len(m.single_episode_evals) == 289
    assert m.eval_var == pytest.approx(np.var(m.single_episode_evals))
    random_score = m.evaluate(BlockOutput("rand", env=env, policy=BasePolicy(RandomPolicy(), "generic_regressor")))
    assert len(m.single_episode_evals) == 289
    assert fqi_score > random_score + 0.2  # measured: 0.11 against -0.32
    assert all(-1.0 <= r <= 1.0 for r in m.single_episode_evals)


@pytest.mark.slow
def test_batch_returns_equal_plain_rollouts_of_the_greedy_policy(env, fitted):
    out = fitted.replace(policy=fitted.policy)
    out.make_policy_deterministic()
    m = GridStartsDiscountedReward("grid", verbosity=0)
    m.evaluate(out, env=env)
    starts = m.starting_states()
    for k in (0, 100, 144, 200, 288):
        assert m.single_episode_evals[k] == pytest.approx(rollout(out.policy, env, starts[k]), abs=1e-12)


def test_a_coarser_grid_and_its_config(env, fitted):
    m = GridStartsDiscountedReward("g3", n_points=(3, 2), verbosity=0)
    m.evaluate(fitted, env=env)
    assert len(m.single_episode_evals) == 6
    assert m.config() == {"low": [-1.0, -3.0], "high": [1.0, 3.0], "n_points": [3, 2]}


@pytest.mark.slow
def test_in_a_pipeline_it_is_the_evaluation_and_a_rerun_is_served_from_the_store(env, store):
    metric = GridStartsDiscountedReward("grid", verbosity=0)
    pipe = OfflineRLPipeline(list_of_block_objects=[data_block(1500), fqi_block(metric)], eval_metric=metric,
                             obj_name="pipe", verbosity=0)
    out = pipe.learn(env=env, store=store, progress=False)
    assert len(out.policy_eval["per_episode"]) == 289
    direct = GridStartsDiscountedReward("grid", verbosity=0).evaluate(out, env=env)
    assert out.policy_eval["eval_mean"] == pytest.approx(direct)
    again = pipe.learn(env=env, store=store, progress=False)
    assert [r.status for r in pipe.last_run.records] == ["hit"] * len(pipe.last_run.records)
    assert again.policy_eval["eval_mean"] == out.policy_eval["eval_mean"]


@pytest.mark.parametrize("kwargs, error, words", [
    ({"low": (-1.0,), "high": (1.0, 3.0)}, ArloValueError, "'low' has 1 entries"),
    ({"low": (1.0, -3.0), "high": (-1.0, 3.0)}, ArloValueError, "'low' must be <= 'high'"),
    ({"low": "ab"}, ArloTypeError, "'low' must be a sequence of numbers"),
    ({"high": (1.0, np.nan)}, ArloValueError, "'high' must hold"),
    ({"n_points": 0}, ArloValueError, "'n_points' must be an int >= 1"),
    ({"n_points": (17, 17, 17)}, ArloValueError, "'n_points' has 3 entries"),
    ({"n_points": True}, ArloTypeError, "'n_points' must be an int or a sequence"),
    ({"n_points": (17, 2.5)}, ArloValueError, "'n_points' must be an int >= 1"),
])
def test_bad_arguments_are_refused_by_name(kwargs, error, words):
    with pytest.raises(error, match=words):
        GridStartsDiscountedReward("bad", verbosity=0, **kwargs)


def test_bad_evaluation_inputs_are_refused(env, fitted):
    m = GridStartsDiscountedReward("grid", verbosity=0)
    with pytest.raises(ArloTypeError, match="BlockOutput with a policy"):
        m.evaluate("not an output", env=env)
    with pytest.raises(ArloValueError, match="needs an environment"):
        m.evaluate(fitted.replace(env=None))
    lqg = LQG(obj_name="lqg3", A=np.eye(3), B=np.eye(3), Q=np.eye(3), R=np.eye(3), env_noise=np.eye(3),
              controller_noise=np.eye(3), verbosity=0)
    with pytest.raises(ArloValueError, match="grid has 2 dimensions"):
        m.evaluate(fitted, env=lqg)
