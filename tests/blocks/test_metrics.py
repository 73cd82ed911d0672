"""Metrics: DiscountedReward batch vs non-batch, TDError, TimeSeriesRollingAverageDiscountedReward,
and their errors."""

import numpy as np
import pytest

from arlo_dag import (
    ArloValueError,
    BasePolicy,
    BlockOutput,
    DiscountedReward,
    Integer,
    ModelGeneration,
    OfflineRLPipeline,
    SomeSpecificMetric,
    TDError,
    TimeSeriesRollingAverageDiscountedReward,
)
from arlo_dag.blocks.metrics import BatchEvaluationWarning
from stages import LQG, DataGenerationRandomUniformPolicy, ModelGenerationMushroomOfflineFQI
from tests.helpers.toys import RandomStartCarOnHill, SeriesEnv, hp, on_extra_trees


class RandomPolicy:
    def draw_action(self, state):
        return np.array([np.random.randint(2)])


class GainApproximator:
    """The LQG linear controller ``a = K s`` as an approximator with predict()."""

    def __init__(self, K):
        self.K = np.asarray(K)

    def predict(self, states):
        return np.atleast_2d(states) @ self.K.T


def none():
    return SomeSpecificMetric("none", verbosity=0)


def fqi(n_iterations, metric=None):
    block = ModelGenerationMushroomOfflineFQI(eval_metric=metric or none(), obj_name="fqi", verbosity=0)
    return on_extra_trees(block, n_iterations, n_estimators=10)


def gen(n):
    return DataGenerationRandomUniformPolicy(eval_metric=none(), obj_name="gen", verbosity=0,
                                             algo_params={"n_samples": hp(Integer, "n_samples", n)})


@pytest.fixture(scope="module")
def car():
    env = RandomStartCarOnHill(obj_name="rcoh", verbosity=0)
    return env, gen(2000).learn(env=env, store=False).train_data


@pytest.fixture(scope="module")
def fitted(car):
    _, data = car
    return fqi(15).learn(train_data=data, store=False)


# -- DiscountedReward ----------------------------------------------------------------------------------------
@pytest.mark.slow
def test_batch_and_non_batch_agree_on_a_deterministic_q_policy(car, fitted):
    env, _ = car
    out = fitted.replace(policy=fitted.policy)
    out.make_policy_deterministic()
    b = DiscountedReward("b", n_episodes=30, batch=True, verbosity=0)
    nb = DiscountedReward("nb", n_episodes=30, batch=False, verbosity=0)
    b.evaluate(out, env=env)
    nb.evaluate(out, env=env)
    err = 3 * np.sqrt((b.eval_var + nb.eval_var) / 30) + 1e-9
    assert abs(b.eval_mean - nb.eval_mean) <= err
    same = np.isclose(b.single_episode_evals, nb.single_episode_evals).mean()
    assert same >= 0.9  # only Q-value ties may make single episodes differ


def test_batch_and_non_batch_agree_on_lqg_gain_policy():
    lqg = LQG(obj_name="lqg", verbosity=0, horizon=15, max_pos=3.5, max_action=3.5)
    policy = BasePolicy(policy=_Gain(lqg.get_optimal_K()), regressor_type="generic_regressor",
                        approximator=GainApproximator(lqg.get_optimal_K()))
    out = BlockOutput("lqg_out", policy=policy)
    b = DiscountedReward("b", n_episodes=20, batch=True, verbosity=0).evaluate(out, env=lqg)
    nb = DiscountedReward("nb", n_episodes=20, batch=False, verbosity=0).evaluate(out, env=lqg)
    par = DiscountedReward("par", n_episodes=20, batch=False, verbosity=0, n_jobs=2, job_type="thread").evaluate(
        out, env=lqg)
    assert b == pytest.approx(nb, rel=1e-9) and nb == pytest.approx(par, rel=1e-9)
    # the optimal gain beats doing nothing
    zero = BlockOutput("zero", policy=BasePolicy(_Gain(np.zeros((1, 1))), "generic_regressor",
                                                 approximator=GainApproximator(np.zeros((1, 1)))))
    assert b > DiscountedReward("z", n_episodes=20, batch=True, verbosity=0).evaluate(zero, env=lqg)


class _Gain:
    def __init__(self, K):
        self.K = np.asarray(K)

    def draw_action(self, state):
        return self.K @ np.asarray(state)


def test_batch_without_approximator_warns_and_falls_back(car):
    env, _ = car
    out = BlockOutput("random", policy=BasePolicy(RandomPolicy(), "generic_regressor"))
    m = DiscountedReward("b", n_episodes=5, batch=True, verbosity=0)
    with pytest.warns(BatchEvaluationWarning, match="approximator"):
        value = m.evaluate(out, env=env)
    assert value == DiscountedReward("nb", n_episodes=5, verbosity=0).evaluate(out, env=env)


@pytest.mark.parametrize("n", [0, -3, 2.5, True])
def test_n_episodes_must_be_positive_int(n):
    with pytest.raises(ArloValueError, match="n_episodes"):
        DiscountedReward("dr", n_episodes=n)


def test_which_one_is_better_and_requirements():
    dr, td = DiscountedReward("dr", n_episodes=1), TDError("td")
    assert dr.which_one_is_better(1.0, 0.5) == 0 and dr.which_one_is_better(0.5, 1.0) == 1
    assert td.which_one_is_better(0.5, 1.0) == 0 and td.which_one_is_better(1.0, 0.5) == 1
    assert (dr.requires_env, dr.requires_dataset) == (True, False)
    assert (td.requires_env, td.requires_dataset) == (False, True)
    ts = TimeSeriesRollingAverageDiscountedReward("ts", n_episodes_train=2, n_evaluations=2, n_episodes_eval=1)
    assert (ts.requires_env, ts.requires_dataset, ts.higher_is_better) == (True, False, True)
    assert DiscountedReward("a", n_episodes=3).config() != DiscountedReward("a", n_episodes=4).config()


# -- TDError -------------------------------------------------------------------------------------------------
class ZeroQ:
    n_actions = 2

    def predict(self, states):
        return np.zeros((len(states), 2))


def test_td_error_of_fitted_fqi_is_lower_than_untrained(car, fitted):
    _, data = car
    td = TDError("td", verbosity=0)
    fitted_err = td.evaluate(fitted, train_data=data)
    assert len(td.single_episode_evals) == int(data.get_episode_terminals().sum())
    one_iteration = fqi(1).learn(train_data=data, store=False)
    untrained = BlockOutput("zero", policy=BasePolicy(RandomPolicy(), "q_regressor", approximator=ZeroQ()))
    assert fitted_err < TDError("a", verbosity=0).evaluate(one_iteration, train_data=data)
    assert fitted_err < TDError("b", verbosity=0).evaluate(untrained, train_data=data)
    assert fitted_err >= 0
    # by hand: with Q = 0 the TD target is the reward, so each episode's error is its mean squared reward
    rewards, ends = np.asarray(data.get_rewards(), dtype=float), np.flatnonzero(data.get_episode_terminals())
    by_hand = [np.mean(rewards[i:j] ** 2) for i, j in zip(np.r_[0, ends[:-1] + 1], ends + 1)]
    zero_td = TDError("c", verbosity=0)
    assert zero_td.evaluate(untrained, train_data=data) == pytest.approx(np.mean(by_hand))
    np.testing.assert_allclose(zero_td.single_episode_evals, by_hand)


def test_td_error_refuses_generic_regressor(car):
    _, data = car
    out = BlockOutput("g", policy=BasePolicy(RandomPolicy(), "generic_regressor", approximator=ZeroQ()))
    with pytest.raises(ArloValueError, match="generic_regressor"):
        TDError("td").evaluate(out, train_data=data)
    generic = ModelGeneration(eval_metric=TDError("td"), obj_name="generic", regressor_type="generic_regressor")
    with pytest.raises(ArloValueError, match="generic_regressor"):
        generic.learn(train_data=data, store=False)


def test_td_error_in_a_pipeline_uses_the_training_data(car):
    env, data = car
    pipe = OfflineRLPipeline([fqi(5, TDError("td", verbosity=0))], eval_metric=TDError("td", verbosity=0),
                             obj_name="p", verbosity=0)
    out = pipe.learn(train_data=data, store=False, progress=False)
    direct = TDError("td2", verbosity=0).evaluate(out, train_data=data)
    assert out.policy_eval["eval_mean"] == pytest.approx(direct)


# -- TimeSeriesRollingAverageDiscountedReward -----------------------------------------------------------------
def test_time_series_rolling_windows_offline():
    env = SeriesEnv("series")
    ts = TimeSeriesRollingAverageDiscountedReward("ts", n_episodes_train=20, n_evaluations=3, n_episodes_eval=4,
                                                  data_gen_block=gen(200), verbosity=0)
    block = fqi(5, ts)
    SeriesEnv.starts = []
    value = ts.evaluate(BlockOutput("unused", env=env), block=block, env=env)
    assert ts.windows == [(0, 100, 101, 121), (0, 120, 121, 141), (0, 140, 141, 161)]
    # the evaluation episodes started inside their windows, after the training ones
    eval_starts = [s for s in SeriesEnv.starts if s[0] > 0]
    assert len(eval_starts) == 3 * 4 and all(lo <= t <= hi - 5 for lo, hi, t in eval_starts)
    assert len(ts.single_episode_evals) == 3 and ts.eval_var >= 0
    # the learnt policy guesses the sine's direction: far better than chance (return 0)
    assert value > 2.0


@pytest.mark.slow
def test_time_series_parallel_windows_match_serial_and_pipeline_passes_block():
    env = SeriesEnv("series")
    kw = dict(n_episodes_train=10, n_evaluations=2, n_episodes_eval=3, data_gen_block=gen(100), verbosity=0)
    serial = TimeSeriesRollingAverageDiscountedReward("ts", **kw)
    threads = TimeSeriesRollingAverageDiscountedReward("ts", n_jobs=2, job_type="thread", **kw)
    block = fqi(3, serial)
    a = serial.evaluate(BlockOutput("u", env=env), block=block, env=env)
    b = threads.evaluate(BlockOutput("u", env=env), block=block, env=env)
    assert a == pytest.approx(b)
    pipe = OfflineRLPipeline([gen(100), fqi(3, serial)], eval_metric=serial, obj_name="p", verbosity=0)
    out = pipe.learn(env=env, store=False, progress=False)
    assert out.policy_eval["eval_mean"] == pytest.approx(a)


def test_time_series_errors(car):
    env, _ = car
    ts = TimeSeriesRollingAverageDiscountedReward("ts", n_episodes_train=2, n_evaluations=1, n_episodes_eval=1,
                                                  data_gen_block=gen(50), verbosity=0)
    block = fqi(1, ts)
    with pytest.raises(ArloValueError, match="min_time_step_for_time_series_evaluation"):
        ts.evaluate(BlockOutput("u", env=env), block=block, env=env)
    no_gen = TimeSeriesRollingAverageDiscountedReward("ts", n_episodes_train=2, n_evaluations=1, n_episodes_eval=1)
    with pytest.raises(ArloValueError, match="data_gen_block"):
        no_gen.evaluate(BlockOutput("u", env=SeriesEnv("s")), block=block, env=SeriesEnv("s"))
    with pytest.raises(ArloValueError, match="block"):
        ts.evaluate(BlockOutput("u", env=SeriesEnv("s")), block=None, env=SeriesEnv("s"))
    for bad in ({"n_episodes_train": 0}, {"n_evaluations": -1}, {"n_episodes_eval": 0}):
        kw = {"n_episodes_train": 2, "n_evaluations": 1, "n_episodes_eval": 1, **bad}
        with pytest.raises(ArloValueError):
            TimeSeriesRollingAverageDiscountedReward("ts", **kw)


@pytest.mark.slow
def test_time_series_rolling_windows_online_block():
    """The online branch: each window relearns a PPO block on the window's episodes, then evaluates it."""
    import stages
    from arlo_dag import OnlineRLPipeline
    from tests.stages.test_online_contract import tiny

    env = SeriesEnv("series")
    ts = TimeSeriesRollingAverageDiscountedReward("ts", n_episodes_train=4, n_evaluations=2, n_episodes_eval=2,
                                                  n_episodes_per_fit=2, verbosity=0)
    ppo = tiny(stages.ModelGenerationMushroomOnlinePPO(ts, "ppo", verbosity=0), replay=False)
    pipe = OnlineRLPipeline([ppo], eval_metric=ts, obj_name="p", verbosity=0)
    SeriesEnv.starts = []
    out = pipe.learn(env=env, store=False, progress=False)
    assert len(out.policy_eval["per_episode"]) == 2  # one rolling average per window
    assert np.isfinite(out.policy_eval["eval_mean"])
    # training and evaluation episodes started inside the windows the metric set on the env
    assert any(lo > 0 for lo, _, _ in SeriesEnv.starts)
