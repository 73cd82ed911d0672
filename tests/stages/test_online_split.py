"""An online block is two nodes: training (no metric in its params; it stores the policy at every
evaluation point) and evaluation (the metric; it makes ``dict_of_evals``).  A new metric re-runs only
the evaluation, and the curve equals the one of the single stage this replaced."""

import numpy as np
import pytest
from mushroom_rl.utils.parameters import Parameter

import stages
from arlo_dag import BlockOutput, DiscountedReward, Metric, OnlineRLPipeline, StageError
from arlo_dag.engine.run import plan_blocks
from stages.online.loop import AgentBundle, EvaluationPoint, run_online_training
from tests.stages.test_online_contract import cartpole, lqg, metric, tiny


def dqn(m, **extra):
    block = stages.ModelGenerationMushroomOnlineDQN(m, "dqn", verbosity=0)
    kw = dict(n_episodes=None, n_episodes_per_fit=None, n_steps=200, n_steps_per_fit=1, n_epochs=2,
              initial_replay_size=100, batch_size=16, lr=1e-2, epsilon=Parameter(0.2), target_update_frequency=50)
    kw.update(extra)
    return block.set_param_values(**kw)


def gpomdp(m):
    block = stages.ModelGenerationMushroomOnlineGPOMDP(m, "gpomdp", verbosity=0)
    return block.set_param_values(n_episodes=4, n_episodes_per_fit=2, n_epochs=2)


def curve(out):
    return {k: [float(x) for x in v] for k, v in out.extras["dict_of_evals"].items()}


# -- the same curve as the single stage ---------------------------------------------------------------------
# Recorded with the single online stage (training and evaluation interleaved, commit 9980508) on the
# pinned numpy/torch/MushroomRL: a batch DiscountedReward has no effect on the global generators, so
# training saw the same random stream then as it does now.

@pytest.mark.slow
def test_dqn_curve_equals_the_single_stage():
    out = dqn(DiscountedReward("dr", n_episodes=3, batch=True, verbosity=0)).learn(env=cartpole(), store=False)
    untrained = [-0.8145062499999999, -0.8573749999999999, -0.6983372960937497]
    assert curve(out) == {0: untrained, 100: untrained,
                          300: [-0.8573749999999999, -0.7737809374999999, -0.8573749999999999],
                          500: [-0.6983372960937497, -0.44012666865176525, -0.48767497911552943]}
    q = out.policy.approximator.predict(np.array([[0.1, -0.2], [0.0, 0.3]]))
    np.testing.assert_allclose(q, [[2.127934455871582, 2.511641025543213, 2.206357479095459],
                                   [1.5918161869049072, 2.3005712032318115, 2.201563596725464]], rtol=1e-6)


def test_gpomdp_curve_equals_the_single_stage():
    out = gpomdp(DiscountedReward("dr", n_episodes=3, batch=True, verbosity=0)).learn(env=lqg(), store=False)
    assert curve(out) == {0: [-3.3694714448773686, -3.1442931963086536, -2.7153293213455787],
                          40: [-3.485590667874968, -3.0678545243394577, -2.7202662391159347],
                          80: [-3.463501514356352, -3.1013891733266403, -2.6914820927938576]}


@pytest.mark.slow
def test_training_no_longer_depends_on_the_metric():
    # The single stage evaluated between epochs; a non-batch DiscountedReward reseeds numpy's global
    # generator per episode, so GPOMDP's exploration (numpy draws) after epoch 1 differed with the
    # metric: at 80 steps it recorded [-3.3191..., -3.4310..., -2.9781...] with batch=False.
    batch = gpomdp(DiscountedReward("dr", n_episodes=3, batch=True, verbosity=0)).learn(env=lqg(), store=False)
    loop = gpomdp(DiscountedReward("dr", n_episodes=3, batch=False, verbosity=0)).learn(env=lqg(), store=False)
    assert curve(loop) == curve(batch)  # same policies, and both modes play the same episodes
    np.testing.assert_array_equal(loop.policy.approximator.get_weights(), batch.policy.approximator.get_weights())


# -- the plan: two nodes, the metric only in the evaluation's params ----------------------------------------

def _plan(block):
    return plan_blocks([block], env=lqg().to_spec(), eval_metric=metric(), owner=block)


def test_training_params_hold_no_metric_and_its_key_ignores_it():
    a = _plan(gpomdp(DiscountedReward("dr", n_episodes=2, batch=True, verbosity=0)))
    b = _plan(gpomdp(DiscountedReward("dr", n_episodes=3, batch=True, verbosity=0)))
    assert [n.name for n in a.nodes] == ["0:gpomdp/train", "0:gpomdp", "1:evaluate"]
    train = a.node("0:gpomdp/train")
    assert not any(isinstance(v, Metric) for v in train.params.values())
    assert train.key == b.node("0:gpomdp/train").key
    assert a.node("0:gpomdp").key != b.node("0:gpomdp").key
    assert a.node("0:gpomdp").upstream == "0:gpomdp/train"


@pytest.mark.slow
def test_swapping_the_metric_recomputes_only_evaluation_nodes(store):
    block = tiny(stages.ModelGenerationMushroomOnlineDQN(DiscountedReward("dr", n_episodes=2, batch=True,
                                                                          verbosity=0), "dqn", verbosity=0))
    pipe = OnlineRLPipeline([block], eval_metric=metric(), obj_name="pipe", verbosity=0)
    first = pipe.learn(env=cartpole(), store=store, progress=False)
    names = ["0:dqn/train", "0:dqn", "1:evaluate"]
    assert [(r.name, r.status) for r in pipe.last_run.records] == [(n, "miss") for n in names]
    assert all(len(v) == 2 for v in first.extras["dict_of_evals"].values())
    assert block.dict_of_evals == first.extras["dict_of_evals"]  # a pipeline's run sets it too

    block.set_metric(DiscountedReward("dr", n_episodes=3, batch=True, verbosity=0))
    second = pipe.learn(env=cartpole(), store=store, progress=False)
    assert [(r.name, r.status) for r in pipe.last_run.records] == [
        ("0:dqn/train", "hit"), ("0:dqn", "miss"), ("1:evaluate", "miss")]
    assert second.extras["dict_of_evals"].keys() == first.extras["dict_of_evals"].keys()
    assert all(len(v) == 3 for v in second.extras["dict_of_evals"].values())
    assert [v[:2] for v in second.extras["dict_of_evals"].values()] == list(first.extras["dict_of_evals"].values())
    assert second.policy_eval == first.policy_eval  # the pipeline's metric, the same policy

    pipe.learn(env=cartpole(), store=store, progress=False)
    assert [r.status for r in pipe.last_run.records] == ["hit", "hit", "hit"]


# -- the stored points -----------------------------------------------------------------------------------------

@pytest.mark.slow
def test_training_stores_a_copy_of_the_policy_at_each_evaluation_point():
    block = dqn(metric())
    out = run_online_training(block.stage_params(), cartpole().to_spec(), block.seeder, stages.build_dqn)
    points = out.extras["evaluation_points"]
    assert [p.steps for p in points] == [0, 100, 300, 500] and [p.epochs for p in points] == [0, 0, 1, 2]
    assert all(isinstance(p, EvaluationPoint) for p in points)
    states = np.random.default_rng(0).uniform(-1, 1, (6, 2))
    q = [p.policy.approximator.predict(states) for p in points]
    assert not np.allclose(q[1], q[3])  # snapshots, not the live network
    np.testing.assert_array_equal(q[3], out.policy.approximator.predict(states))
    assert out.policy is not points[-1].policy


# -- failures classified by type and state, not by message ---------------------------------------------------

class _Agent:
    """A minimal MushroomRL-style agent whose fit fails (``mode``: 'nan' weights, or 'plain')."""

    preprocessors = []
    next_action = None

    def __init__(self, mode):
        self.mode, self.w = mode, np.zeros(2)

    def episode_start(self):
        pass

    def draw_action(self, state):
        return np.array([0])

    def fit(self, dataset, **info):
        if self.mode == "nan":
            self.w[:] = np.nan
            raise RuntimeError("the solver stopped")
        raise ValueError("an inf-looking message: invalid values, must be positive")

    def stop(self):
        pass


def _fake_builder(mode):
    def build(params, mdp_info, name):
        agent = _Agent(mode)
        return AgentBundle(agent=agent, make_policy=lambda: (None, None), weights=lambda: [agent.w])
    return build


def test_a_failure_is_a_stage_error_only_when_the_weights_went_non_finite(monkeypatch):
    import stages.online.loop as loop

    monkeypatch.setattr(loop, "output_policy", lambda *a: None)
    params = dict(block_obj_name="fake", block_regressor_type="generic_regressor", n_epochs=1, n_steps=5,
                  n_steps_per_fit=5, n_episodes=None, n_episodes_per_fit=None)
    with pytest.raises(StageError, match="'fake'.*NaN or inf weights.*RuntimeError"):
        run_online_training(params, cartpole().to_spec(), 0, _fake_builder("nan"))
    with pytest.raises(ValueError, match="inf-looking") as info:
        run_online_training(params, cartpole().to_spec(), 0, _fake_builder("plain"))
    assert not isinstance(info.value, StageError)


def test_the_evaluation_stage_skips_a_metric_that_cannot_score_a_policy():
    from arlo_dag.engine.metric import SomeSpecificMetric

    upstream = BlockOutput("t", env=lqg().to_spec(), extras={"evaluation_points": [], "n_steps_total": 7})
    out = stages.online_evaluation_stage({"upstream": upstream, "metric": SomeSpecificMetric("none"),
                                          "block_obj_name": "b"}, None, upstream.env, 0)
    assert out.extras == {"dict_of_evals": {}, "n_steps_total": 7}
