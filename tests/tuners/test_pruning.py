"""Pruning: online trials report each epoch from the Dask workers and an Optuna pruner stops
the unpromising ones; pruned trials are recorded as pruned (table, study, summary) and their finished
epochs stay in the store; the reporter changes no result and no cache key."""

import json

import numpy as np
import optuna
import pytest

import stages
from arlo_dag import ArloTypeError, ArloValueError, DaskExecutor, DiscountedReward, LoadSameEnv, Real, TunerOptuna
from arlo_dag.tuners.pruning import EpochReporter, report_epoch, reporting
from arlo_dag.tuners.trials import seed_agent

N_EPOCHS = 4


def lqg():
    """1-d LQG where GPOMDP's step size decides how fast the curve rises (small eps: slowly)."""
    return stages.LQG("lqg", R=0.1 * np.eye(1), max_pos=3.0, max_action=3.0, env_noise=0.01 * np.eye(1),
                      horizon=20, gamma=0.9, verbosity=0)


def gpomdp(metric, n_epochs=N_EPOCHS):
    block = stages.ModelGenerationMushroomOnlineGPOMDP(metric, "gpomdp", verbosity=0)
    block.set_param_values(n_episodes=10, n_episodes_per_fit=10, n_epochs=n_epochs)
    params = block.get_params()
    params["eps"] = Real(hp_name="eps", current_actual_value=0.01, obj_name="eps_gpomdp", range_of_values=[1e-4, 1.0],
                         log=True, to_mutate=True)
    block.set_params(params)
    return block


def tuner(tmp_path, name, pruner, n_trials=8, batch=True, **kw):
    metric = DiscountedReward("dr", n_episodes=10, batch=batch, verbosity=0)
    return TunerOptuna(block_to_opt=gpomdp(metric), eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name=name,
                       sampler="RANDOM", n_trials=n_trials, n_holdout_seeds=0, run_dir=str(tmp_path / name),
                       verbosity=0, progress=False, create_heatmap=False, pruner=pruner, **kw)


@pytest.fixture(scope="module")
def two_workers():
    """A real distributed LocalCluster: two worker processes of one thread each."""
    with DaskExecutor(n_workers=2) as ex:
        ex.client.wait_for_workers(2, timeout=120)
        assert len(ex.client.nthreads()) == 2
        yield ex


@pytest.mark.slow
@pytest.mark.dask
def test_median_pruner_on_two_dask_workers(tmp_path, two_workers):
    store = str(tmp_path / "store")
    t = tuner(tmp_path, "pruned", optuna.pruners.MedianPruner(n_startup_trials=2, n_warmup_steps=0))
    t.tune(env=lqg(), store=store, executor=two_workers)
    rows = t.trial_rows
    assert len(rows) == 8 and {r["status"] for r in rows} <= {"complete", "pruned"}
    assert len({r["worker"] for r in rows}) == 2  # the trials ran on both worker processes
    pruned = [r for r in rows if r["status"] == "pruned"]
    complete = [r for r in rows if r["status"] == "complete"]
    assert pruned and len(complete) >= 2
    # the study: the same states, the workers' reports as intermediate values
    study = {tr.number: tr for tr in t.study.get_trials()}
    for r in rows:
        tr = study[r["trial"]]
        steps = sorted(tr.intermediate_values)
        if r["status"] == "complete":
            assert tr.state == optuna.trial.TrialState.COMPLETE
            assert steps == list(range(1, N_EPOCHS + 1))
            # the last epoch's report is the trial's own evaluation (the same seeded metric, the final policy)
            assert tr.intermediate_values[N_EPOCHS] == r["eval_mean"] == tr.value
        else:
            assert tr.state == optuna.trial.TrialState.PRUNED
            assert steps == list(range(1, r["pruned_step"] + 1)) and r["pruned_step"] < N_EPOCHS
            assert tr.user_attrs["pruned_step"] == r["pruned_step"]
            assert r["eval_mean"] == tr.intermediate_values[r["pruned_step"]] == tr.value
    # the summary counts them; a pruned trial is never the best
    summary = json.load(open(tmp_path / "pruned" / "summary.json"))
    assert summary["n_pruned"] == len(pruned) and summary["n_failed"] == 0 and summary["pruner"] == "MedianPruner"
    assert summary["best_trial"] == max(complete, key=lambda r: r["eval_mean"])["trial"]
    assert t.trials_dataframe().status.value_counts()["pruned"] == len(pruned)
    # a pruned trial left no training entry claiming to be its result, but its finished epochs stay: the same
    # configuration learnt again, here in the test's long-lived process, continues from the last one (this
    # once missed after the whole suite: a caller's remembered code digest embedded a callee's stale one,
    # see test_mutation_catalogue.test_46)
    row = pruned[0]
    agent = seed_agent(t.make_agent(t.ledger.hps_of_row(row)), t.seeds[0], t.eval_metric)
    agent.learn(env=lqg(), store=store, progress=False)
    train = next(r for r in agent.last_run.records if r.name.endswith("/train"))
    assert train.status == "miss" and train.reason.startswith(f"continued from n_epochs={row['pruned_step']}"), \
        (train.status, train.reason)


@pytest.mark.dask
def test_a_storage_the_workers_cannot_reach_is_refused(tmp_path, two_workers):
    t = tuner(tmp_path, "mem", "median", storage=optuna.storages.InMemoryStorage())
    with pytest.raises(ArloValueError, match="storage they can reach"):
        t.tune(env=lqg(), store=str(tmp_path / "store"), executor=two_workers)
    assert t.trial_rows == []


@pytest.mark.slow
def test_the_reporter_changes_no_result_and_no_key(tmp_path):
    """A pruner that never prunes evaluates every epoch (non-batch metric: it draws episodes with numpy's
    global generator, which GPOMDP explores with): the trials equal a run without a pruner, and a run
    without a pruner on the same store finds every stage stored."""
    never = optuna.pruners.ThresholdPruner(lower=-1e12)
    store = str(tmp_path / "store")
    with_pruner = tuner(tmp_path, "with", never, n_trials=3, batch=False)
    with_pruner.tune(env=lqg(), store=store)
    assert {r["status"] for r in with_pruner.trial_rows} == {"complete"}
    assert all(len(tr.intermediate_values) == N_EPOCHS for tr in with_pruner.study.get_trials())
    again = tuner(tmp_path, "again", None, n_trials=3, batch=False)
    again.tune(env=lqg(), store=store)
    assert all(r["cache_misses"] == 0 for r in again.trial_rows)
    fresh = tuner(tmp_path, "fresh", None, n_trials=3, batch=False)
    fresh.tune(env=lqg(), store=str(tmp_path / "other_store"))
    assert [r["eval_mean"] for r in fresh.trial_rows] == [r["eval_mean"] for r in with_pruner.trial_rows]
    assert all(not tr.intermediate_values for tr in fresh.study.get_trials())


def test_pruner_arguments_and_the_hook_without_a_reporter(tmp_path):
    with pytest.raises(ArloValueError, match="'pruner' must be one of"):
        tuner(tmp_path, "bad", "asha")
    with pytest.raises(ArloTypeError, match="'pruner' must be None"):
        tuner(tmp_path, "bad", 3)
    assert tuner(tmp_path, "nop", optuna.pruners.NopPruner()).pruner_label == "NopPruner"
    report_epoch(1, None, None, n_epochs=2)  # no reporter installed: nothing happens
    reporter = EpochReporter("s", "journal", str(tmp_path), 0, 0, optuna.pruners.MedianPruner())
    with reporting(reporter):
        with reporting(None):
            report_epoch(1, None, None, n_epochs=2)  # switched off inside
    assert reporter.reports == []


class _StubTrial:
    """Stands in for the Optuna trial: records reports, prunes when told."""

    def __init__(self, prune):
        self.prune, self.reported, self.asked = prune, [], 0

    def report(self, value, step):
        self.reported.append((step, value))

    def should_prune(self):
        self.asked += 1
        return self.prune


class _FixedValue(EpochReporter):
    def evaluate(self, policy, env):
        return -float(self.seed_index)


@pytest.mark.slow
def test_steps_across_seeds_and_the_last_epoch_is_never_pruned(tmp_path):
    reporter = _FixedValue("s", "journal", str(tmp_path), 0, 7, optuna.pruners.MedianPruner())
    reporter._trial = _StubTrial(prune=False)
    with reporting(reporter.for_seed(0, None, n_seeds=2)):
        for epoch in (1, 2, 3):
            report_epoch(epoch, None, None, n_epochs=3)
    with reporting(reporter.for_seed(1, None, n_seeds=2)):
        for epoch in (1, 2, 3):
            report_epoch(epoch, None, None, n_epochs=3)
    assert reporter._trial.reported == [(1, 0.0), (2, 0.0), (3, 0.0), (4, -1.0), (5, -1.0), (6, -1.0)]
    assert reporter._trial.asked == 5  # not at the trial's very last epoch (seed 1, epoch 3)
    reporter._trial = _StubTrial(prune=True)
    with reporting(reporter.for_seed(0, None, n_seeds=1)):
        with pytest.raises(optuna.TrialPruned, match="trial 7 pruned at step 1"):
            report_epoch(1, None, None, n_epochs=3)
        report_epoch(3, None, None, n_epochs=3)  # the last epoch completes
    assert (reporter.last_step, reporter.last_value) == (3, 0.0)
