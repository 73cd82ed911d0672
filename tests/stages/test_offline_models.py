"""Offline model generation blocks: DoubleFQI and LSPI learn on CarOnHill, regressor types,
deterministic policies, pickling, and the errors raised before learning."""

import pickle

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor

from arlo_dag import (
    ArloValueError,
    BasePolicy,
    BlockOutput,
    CapabilityError,
    Categorical,
    DiscountedReward,
    Integer,
    SomeSpecificMetric,
    StageError,
)
from arlo_dag.units.policy import GreedyQPolicy
from stages import (
    LQG,
    DataGenerationRandomUniformPolicy,
    ModelGenerationMushroomOfflineDoubleFQI,
    ModelGenerationMushroomOfflineFQI,
    ModelGenerationMushroomOfflineLSPI,
)
from tests.helpers.toys import RandomStartCarOnHill, hp, on_extra_trees


class RandomPolicy:
    def __init__(self, n_actions):
        self.n_actions = n_actions

    def draw_action(self, state):
        return np.array([np.random.randint(self.n_actions)])


class NaNRegressor:
    """A regressor that learns nothing and predicts NaN."""

    def __init__(self, **kwargs):
        pass

    def fit(self, x, y):
        return self

    def predict(self, x):
        return np.full(len(x), np.nan)


def none():
    return SomeSpecificMetric("none", verbosity=0)


def gen_data(env, n, seed=2):
    gen = DataGenerationRandomUniformPolicy(eval_metric=none(), obj_name="gen", seeder=seed, verbosity=0,
                                            algo_params={"n_samples": hp(Integer, "n_samples", n)})
    return gen.learn(env=env, store=False).train_data


def tree_block(cls, n_iterations, regressor_type="action_regressor", approximator=ExtraTreesRegressor):
    block = cls(eval_metric=none(), obj_name=cls.__name__, regressor_type=regressor_type, verbosity=0)
    return on_extra_trees(block, n_iterations, n_estimators=15, approximator=approximator)


@pytest.fixture(scope="module")
def car():
    env = RandomStartCarOnHill(obj_name="rcoh", verbosity=0)
    return env, gen_data(env, 3000)


def returns(out, env, n=20, batch=False):
    return DiscountedReward(obj_name="dr", n_episodes=n, batch=batch, verbosity=0).evaluate(out, env=env)


@pytest.fixture(scope="module")
def random_return(car):
    env, _ = car
    return returns(BlockOutput("random", policy=BasePolicy(RandomPolicy(2), "generic_regressor")), env)


@pytest.mark.slow
def test_double_fqi_improves_over_untrained_and_random(car, random_return):
    env, data = car
    untrained = tree_block(ModelGenerationMushroomOfflineDoubleFQI, 1).learn(train_data=data, store=False)
    trained = tree_block(ModelGenerationMushroomOfflineDoubleFQI, 20).learn(train_data=data, store=False)
    r_untrained, r_trained = returns(untrained, env, batch=True), returns(trained, env, batch=True)
    assert r_trained > r_untrained + 0.05
    assert r_trained > random_return + 0.1
    # DoubleFQI holds two Q-functions (one per half of the data)
    assert len(trained.policy.approximator.model) == 2


@pytest.mark.slow
def test_lspi_improves_over_random(car, random_return):
    env, data = car
    out = ModelGenerationMushroomOfflineLSPI(eval_metric=none(), obj_name="lspi", verbosity=0).learn(
        train_data=data, store=False)
    assert out.policy.regressor_type == "action_regressor"
    assert returns(out, env, batch=True) > random_return + 0.1


@pytest.mark.slow
def test_lspi_regressor_types_fit_the_same_q(car):
    _, data = car
    outs = {}
    for rt in ("action_regressor", "q_regressor"):
        block = ModelGenerationMushroomOfflineLSPI(eval_metric=none(), obj_name="lspi", regressor_type=rt, verbosity=0)
        params = block.get_params()
        params["basis"].current_actual_value = "polynomial"
        params["n_basis_per_dim"].current_actual_value = 2
        block.set_params(params)
        outs[rt] = block.learn(train_data=data, store=False)
    states = data.get_states()[:50]
    np.testing.assert_allclose(outs["action_regressor"].policy.predict_q(states),
                               outs["q_regressor"].policy.predict_q(states), rtol=1e-6, atol=1e-8)


def test_fqi_q_regressor_multi_output(car):
    _, data = car
    out = tree_block(ModelGenerationMushroomOfflineFQI, 3, regressor_type="q_regressor").learn(train_data=data,
                                                                                                 store=False)
    assert out.policy.predict_q(data.get_states()[:7]).shape == (7, 2)


def test_n_train_samples_is_a_tunable_integer():
    for cls in (ModelGenerationMushroomOfflineDoubleFQI, ModelGenerationMushroomOfflineLSPI):
        block = cls(eval_metric=none(), obj_name="b", verbosity=0)
        params = block.get_params()
        assert isinstance(params["n_train_samples"], Integer)
        assert params["n_train_samples"].current_actual_value == 10000
        params["n_train_samples"].current_actual_value = 500
        block.set_params(params)
        assert block.get_params()["n_train_samples"].current_actual_value == 500
        assert "n_train_samples" not in block.algo_params


@pytest.mark.slow
def test_make_policy_deterministic_and_pickle(car):
    env, data = car
    for block in (tree_block(ModelGenerationMushroomOfflineDoubleFQI, 5),
                  ModelGenerationMushroomOfflineLSPI(eval_metric=none(), obj_name="lspi", verbosity=0)):
        out = block.learn(train_data=data, store=False)
        assert out.make_policy_deterministic() is out
        assert isinstance(out.policy.policy, GreedyQPolicy)
        states = data.get_states()[:30]
        q = out.policy.predict_q(states)
        acts = [int(out.policy.draw_action(s)[0]) for s in states]
        assert all(q[i, a] == q[i].max() for i, a in enumerate(acts))
        back = pickle.loads(pickle.dumps(out))
        np.testing.assert_array_equal(back.policy.predict_q(states), q)
        assert returns(back, env, n=5, batch=True) == returns(out, env, n=5, batch=True)


def test_offline_blocks_refuse_box_actions_before_learning():
    lqg = LQG(obj_name="lqg", verbosity=0)
    data = gen_data(lqg, 50)
    for cls in (ModelGenerationMushroomOfflineFQI, ModelGenerationMushroomOfflineDoubleFQI,
                ModelGenerationMushroomOfflineLSPI):
        with pytest.raises(CapabilityError, match="Box action"):
            cls(eval_metric=none(), obj_name="b", verbosity=0).learn(train_data=data, store=False)


@pytest.mark.parametrize("cls", [ModelGenerationMushroomOfflineFQI, ModelGenerationMushroomOfflineDoubleFQI,
                                 ModelGenerationMushroomOfflineLSPI])
def test_regressor_type_checks(cls):
    with pytest.raises(ArloValueError, match="generic_regressor"):
        cls(eval_metric=none(), obj_name="b", regressor_type="generic_regressor", verbosity=0)
    with pytest.raises(ArloValueError, match="regressor_type"):
        cls(eval_metric=none(), obj_name="b", regressor_type="tree_regressor", verbosity=0)


def test_nan_learning_raises_stage_error(car):
    _, data = car
    for cls in (ModelGenerationMushroomOfflineFQI, ModelGenerationMushroomOfflineDoubleFQI):
        with pytest.raises(StageError, match="NaN"):
            tree_block(cls, 2, approximator=NaNRegressor).learn(train_data=data, store=False)


def test_nan_rewards_raise_stage_error_before_learning(car):
    _, data = car
    rewards = data.get_rewards().copy()
    rewards[3] = np.nan
    bad = data.copy_with(rewards=rewards)  # missing values are NaN in a dataset, so this is allowed
    with pytest.raises(StageError, match="NaN"):
        ModelGenerationMushroomOfflineLSPI(eval_metric=none(), obj_name="lspi", verbosity=0).learn(
            train_data=bad, store=False)


def test_lspi_unknown_basis_refused(car):
    _, data = car
    block = ModelGenerationMushroomOfflineLSPI(eval_metric=none(), obj_name="lspi", verbosity=0)
    params = block.get_params()
    params["basis"] = hp(Categorical, "basis", "wavelets")
    block.set_params(params)
    with pytest.raises(ArloValueError, match="basis"):
        block.learn(train_data=data, store=False)


@pytest.mark.slow
def test_offline_pipeline_example_runs():
    import importlib.util
    from pathlib import Path

    from arlo_dag import OfflineRLPipeline

    path = Path(__file__).resolve().parents[2] / "pipelines" / "offline_double_fqi.py"
    spec = importlib.util.spec_from_file_location("offline_double_fqi_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert isinstance(module.pipeline, OfflineRLPipeline) and module.train_data is None
    module.pipeline.list_of_block_objects[0].algo_params["n_samples"].current_actual_value = 1500
    out = module.pipeline.learn(env=module.env, train_data=module.train_data, store=False, progress=False)
    assert np.isfinite(out.policy_eval["eval_mean"]) and len(out.policy_eval["per_episode"]) == 50
