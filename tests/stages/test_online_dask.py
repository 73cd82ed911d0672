"""An online block's torch policy learns, is stored and is evaluated on a Dask worker process (its
training and evaluation nodes both run there)."""

import pytest

import stages
from arlo_dag import DaskExecutor, OnlineRLPipeline
from tests.stages.test_online_contract import cartpole, metric, tiny


def _pipeline():
    block = tiny(stages.ModelGenerationMushroomOnlineDQN(metric(), "dqn", verbosity=0), n_steps=200)
    return OnlineRLPipeline([block], eval_metric=metric(), obj_name="dqn_pipe", verbosity=0)


@pytest.mark.slow
@pytest.mark.dask
def test_dqn_policy_on_a_dask_worker_matches_the_serial_run(store):
    serial = _pipeline().learn(env=cartpole(), store=False, progress=False)
    with DaskExecutor(n_workers=1) as ex:
        pipe = _pipeline()
        on_worker = pipe.learn(env=cartpole(), store=store, executor=ex, progress=False)
        assert [(r.name, r.status) for r in pipe.last_run.records] == [
            ("0:dqn/train", "miss"), ("0:dqn", "miss"), ("1:evaluate", "miss")]
        again = _pipeline()
        from_store = again.learn(env=cartpole(), store=store, executor=ex, progress=False)
        assert [r.status for r in again.last_run.records] == ["hit", "hit", "hit"]
    assert on_worker.policy_eval["eval_mean"] == pytest.approx(serial.policy_eval["eval_mean"])
    assert from_store.policy_eval == on_worker.policy_eval
    # the policy that came back from the worker still acts
    state = cartpole().reset()
    assert on_worker.policy.draw_action(state) is not None
