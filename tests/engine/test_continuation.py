"""Budget continuation: a longer run resumes from the store's shorter one, with the result of a run from
scratch; a change to another param starts a new family; a killed run resumes from its last stored point;
points hold only what continuing needs, and a point costlier to write than to refit is skipped.

Most tests set ``$ARLO_DAG_POINT_EVERY=1`` (every point stored, so that they can name the points); the
default rule, by measured cost, has its own tests."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from arlo_dag import Store
from arlo_dag.engine import point_sink
from arlo_dag.engine.continuation import continued_from, stored_values
from arlo_dag.engine.explain import explain_plan
from arlo_dag.engine.stage_context import StageContext

HERE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "helpers")  # continuation_helpers
sys.path.insert(0, HERE)

from continuation_helpers import SlowExtraTrees, car, fqi_pipeline, lspi_pipeline  # noqa: E402

STATES = np.random.default_rng(0).uniform([-1.0, -3.0], [1.0, 3.0], size=(64, 2))


@pytest.fixture(autouse=True)
def every_point(monkeypatch):
    monkeypatch.setenv("ARLO_DAG_POINT_EVERY", "1")


def learn(pipe, store):
    out = pipe.learn(env=car(), store=store, progress=False)
    return out, {r.name: r for r in pipe.last_run.records}


def fqi_node(pipe):
    return next(n for n in pipe.plan(env=car()).nodes if n.block_name == "fqi")


def q_values(out):
    return np.asarray(out.policy.approximator.predict(STATES))


@pytest.mark.slow
@pytest.mark.parametrize("double", [False, True], ids=["FQI", "DoubleFQI"])
@pytest.mark.parametrize("random_state", [0, None], ids=["seeded-trees", "global-rng-trees"])
def test_longer_budget_continues_and_equals_scratch(tmp_path, double, random_state):
    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(2, double=double, random_state=random_state), store)
    longer, rec = learn(fqi_pipeline(5, double=double, random_state=random_state), store)
    assert rec["1:fqi"].status == "miss" and rec["1:fqi"].reason == "continued from n_iterations=2"
    assert continued_from(rec["1:fqi"]) == 2
    scratch, rec_s = learn(fqi_pipeline(5, double=double, random_state=random_state), Store(str(tmp_path / "s")))
    assert continued_from(rec_s["1:fqi"]) is None
    assert np.array_equal(q_values(longer), q_values(scratch))  # bitwise
    assert longer.policy_eval == scratch.policy_eval
    assert stored_values(store, fqi_node(fqi_pipeline(5, double=double, random_state=random_state)).budget.family) \
        == [1, 2, 3, 4, 5]


@pytest.mark.slow
def test_xgboost_default_regressor_continues_bitwise(tmp_path):
    from xgboost import XGBRegressor

    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(2, approximator=XGBRegressor, random_state=3), store)
    longer, rec = learn(fqi_pipeline(4, approximator=XGBRegressor, random_state=3), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=2"
    scratch, _ = learn(fqi_pipeline(4, approximator=XGBRegressor, random_state=3), Store(str(tmp_path / "s")))
    assert np.array_equal(q_values(longer), q_values(scratch))


@pytest.mark.slow
def test_shorter_budget_from_longer_run_and_explain(tmp_path):
    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(4), store)
    pipe = fqi_pipeline(3)
    [why] = [e for e in explain_plan(pipe.plan(env=car()), store, "cont") if e.name == "1:fqi"]
    # FQI's point at 3 holds the targets of iteration 4, not the forest of 3: iteration 3 is refitted from 2
    assert why.status == "miss" and any("would continue from n_iterations=2" in r for r in why.reasons)
    shorter, rec = learn(pipe, store)
    assert rec["1:fqi"].reason == "continued from n_iterations=2"
    from arlo_dag.app.run_command import format_records

    assert "continued from n_iterations=2: " in format_records(pipe.last_run.records)  # what `run` prints
    scratch, _ = learn(fqi_pipeline(3), Store(str(tmp_path / "s")))
    assert np.array_equal(q_values(shorter), q_values(scratch))


@pytest.mark.slow
def test_non_budget_params_make_new_families(tmp_path):
    base = fqi_node(fqi_pipeline(5)).budget
    assert base.name == "n_iterations" and base.value == 5
    assert fqi_node(fqi_pipeline(9)).budget.family == base.family  # only the budget differs
    assert fqi_node(fqi_pipeline(9)).key != fqi_node(fqi_pipeline(5)).key
    others = [fqi_pipeline(5, n_estimators=5), fqi_pipeline(5, random_state=1), fqi_pipeline(5, double=True),
              fqi_pipeline(5, n_samples=201)]
    assert len({base.family, *(fqi_node(p).budget.family for p in others)}) == 5
    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(2), store)
    _, rec = learn(fqi_pipeline(4, n_estimators=5), store)
    assert rec["1:fqi"].reason == ""  # another family: from scratch


@pytest.mark.slow
def test_a_point_gone_from_the_store_is_passed_over_and_stored_again(tmp_path):
    from arlo_dag.engine.continuation import point_key

    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(3), store)
    family = fqi_node(fqi_pipeline(3)).budget.family
    store.delete(point_key(family, 3))  # e.g. cache gc; its index marker stays
    out, rec = learn(fqi_pipeline(4), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=2"
    assert store.contains(point_key(family, 3)) and store.contains(point_key(family, 4))
    scratch, _ = learn(fqi_pipeline(4), Store(str(tmp_path / "s")))
    assert np.array_equal(q_values(out), q_values(scratch))


@pytest.mark.slow
def test_evaluation_node_and_uncached_runs_have_no_budget(tmp_path):
    nodes = fqi_pipeline(3).plan(env=car()).nodes
    assert [n.name for n in nodes if n.budget is not None] == ["1:fqi"]
    out = fqi_pipeline(3).learn(env=car(), store=False, progress=False)
    scratch, _ = learn(fqi_pipeline(3), Store(str(tmp_path / "s")))
    assert np.array_equal(q_values(out), q_values(scratch))


@pytest.mark.slow
def test_turned_off_stores_and_reads_no_points(tmp_path, monkeypatch):
    monkeypatch.setenv("ARLO_DAG_NO_CONTINUATION", "1")
    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(2), store)
    _, rec = learn(fqi_pipeline(3), store)
    assert rec["1:fqi"].reason == "" and stored_values(store, fqi_node(fqi_pipeline(3)).budget.family) == []


@pytest.mark.slow
def test_killed_continuation_resumes_from_its_last_point(tmp_path, monkeypatch):
    root = str(tmp_path / "c")
    budget = 8
    family = fqi_node(fqi_pipeline(budget, approximator=SlowExtraTrees)).budget.family
    env = {**os.environ, "ARLO_TEST_FIT_SLEEP": "0.4", "PYTHONPATH": os.pathsep.join([HERE, os.getcwd()])}
    code = f"import continuation_helpers as h; h.main({root!r}, {budget})"  # the same module name as here
    proc = subprocess.Popen([sys.executable, "-c", code],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 240
    try:
        while len(stored_values(Store(root), family)) < 3:
            assert proc.poll() is None, f"the run ended before it was killed: {proc.stderr.read()[-2000:]!r}"
            assert time.time() < deadline, "no points stored in time"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)  # during the fit of a later iteration (each fit sleeps 0.4 s)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    left = stored_values(Store(root), family)
    assert 3 <= max(left) < budget
    # the killed run's fits read $ARLO_TEST_FIT_SLEEP: its points are continued from only where it is the same
    monkeypatch.setenv("ARLO_TEST_FIT_SLEEP", "0.4")
    out, rec = learn(fqi_pipeline(budget, approximator=SlowExtraTrees), Store(root))
    assert 3 <= continued_from(rec["1:fqi"]) < budget
    monkeypatch.setenv("ARLO_TEST_FIT_SLEEP", "0")  # the reference from scratch, in its own store: no need to wait
    scratch, _ = learn(fqi_pipeline(budget, approximator=SlowExtraTrees), Store(str(tmp_path / "s")))
    assert np.array_equal(q_values(out), q_values(scratch))


@pytest.mark.slow
def test_lspi_larger_cap_continues_and_equals_scratch(tmp_path):
    store = Store(str(tmp_path / "c"))
    learn(lspi_pipeline(2), store)
    longer, rec = learn(lspi_pipeline(6), store)
    assert rec["1:lspi"].reason == "continued from max_iterations=2"
    scratch, rec_s = learn(lspi_pipeline(6), Store(str(tmp_path / "s")))
    assert rec_s["1:lspi"].reason == ""
    assert np.array_equal(q_values(longer), q_values(scratch))
    assert longer.policy_eval == scratch.policy_eval


# -- online blocks: n_epochs ---------------------------------------------------------------------------------------
def _online_cases():
    from mushroom_rl.utils.parameters import Parameter

    import stages

    def lqg():
        return stages.LQG("lqg", R=0.1 * np.eye(1), max_pos=3.0, max_action=3.0, env_noise=0.01 * np.eye(1),
                          horizon=20, gamma=0.9, verbosity=0)

    def cartpole():
        return stages.BaseCartPole("cartpole", horizon=50, verbosity=0)

    steps = dict(n_episodes=None, n_episodes_per_fit=None)
    return {
        "DQN": (stages.ModelGenerationMushroomOnlineDQN, cartpole,
                dict(initial_replay_size=50, n_steps=60, n_steps_per_fit=1, lr=1e-2, epsilon=Parameter(0.1),
                     target_update_frequency=20, batch_size=8, **steps)),
        "PPO": (stages.ModelGenerationMushroomOnlinePPO, cartpole, dict(n_steps=60, n_steps_per_fit=30, **steps)),
        "SAC": (stages.ModelGenerationMushroomOnlineSAC, lqg,
                dict(initial_replay_size=40, batch_size=16, n_steps=40, n_steps_per_fit=1, **steps)),
        "DDPG": (stages.ModelGenerationMushroomOnlineDDPG, lqg,
                 dict(initial_replay_size=40, batch_size=16, n_steps=40, n_steps_per_fit=1, **steps)),
        "GPOMDP": (stages.ModelGenerationMushroomOnlineGPOMDP, lqg, dict(n_episodes=4, n_episodes_per_fit=2)),
    }


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["DQN", "PPO", "SAC", "DDPG", "GPOMDP"])
def test_online_more_epochs_continue_and_equal_scratch(tmp_path, algo):
    from arlo_dag import DiscountedReward

    cls, make_env, settings = _online_cases()[algo]

    def block(n_epochs):
        b = cls(DiscountedReward("dr", n_episodes=2, batch=True, verbosity=0), "online", verbosity=0)
        return b.set_param_values(n_epochs=n_epochs, **settings)

    def run(b, store):
        b.learn(env=make_env(), store=store, progress=False)
        [train] = [r for r in b.last_run.records if r.name.endswith("/train")]
        return b.last_run.outputs[train.name], train

    store = Store(str(tmp_path / "c"))
    run(block(2), store)
    longer_block = block(4)
    longer, rec = run(longer_block, store)
    assert rec.reason == "continued from n_epochs=2"
    [evaluation] = [r for r in longer_block.last_run.records if r.name == "0:online"]
    assert evaluation.reason == "continued from n_epochs=2"  # the evaluation node follows its training node
    scratch_block = block(4)
    scratch, rec_s = run(scratch_block, Store(str(tmp_path / "s")))
    assert rec_s.reason == ""
    x = np.random.default_rng(0).uniform(-1, 1, size=(16, make_env().info.observation_space.shape[0]))
    assert np.array_equal(np.asarray(longer.policy.approximator.predict(x)),
                          np.asarray(scratch.policy.approximator.predict(x)))  # bitwise
    assert longer.extras["n_steps_total"] == scratch.extras["n_steps_total"]
    assert longer_block.dict_of_evals == scratch_block.dict_of_evals and len(scratch_block.dict_of_evals) >= 5
    for a, b in zip(longer.extras["evaluation_points"], scratch.extras["evaluation_points"], strict=True):
        assert (a.steps, a.epochs) == (b.steps, b.epochs)
        qa, qb = a.policy.approximator.predict(x), b.policy.approximator.predict(x)
        assert np.array_equal(np.asarray(qa), np.asarray(qb))


# -- tuners: trials differing only in the budget share their prefixes --------------------------------------------
@pytest.mark.slow
def test_optuna_trials_over_the_budget_share_prefixes(tmp_path, monkeypatch):
    import pandas as pd

    from arlo_dag import LoadSameEnv, TunerOptuna
    from arlo_dag.engine import continuation

    def tune(name, store):
        pipe = fqi_pipeline(3, it_range=(1, 8))
        tuner = TunerOptuna(block_to_opt=pipe, eval_metric=pipe.eval_metric, input_loader=LoadSameEnv("same"),
                            obj_name=name, run_dir=str(tmp_path / name), sampler="RANDOM", n_trials=5,
                            n_holdout_seeds=0, create_heatmap=False, verbosity=0, progress=False)
        before = continuation.points_offered()
        _, best = tuner.tune(env=car(), store=str(store))
        df = pd.read_csv(tmp_path / name / "trials.csv")
        return best, [int(v) for v in df["param:fqi.n_iterations"]], continuation.points_offered() - before

    best, budgets, fitted = tune("with", tmp_path / "s1")
    # each iteration of the family fitted once, and a shorter trial's last iteration again (FQI's points hold
    # the next targets, not the forest); a repeated budget is a plain hit
    expected, seen = 0, set()
    for b in budgets:
        if b not in seen:
            expected += b - max([v for v in range(b) if any(s >= v for s in seen)], default=0)
            seen.add(b)
    assert fitted == expected
    monkeypatch.setenv("ARLO_DAG_NO_CONTINUATION", "1")
    best_off, budgets_off, fitted_off = tune("without", tmp_path / "s2")
    assert budgets_off == budgets and best_off == best
    assert fitted_off == sum(set(budgets))  # a repeated budget is a plain cache hit


@pytest.mark.slow
def test_a_resumed_online_run_reports_every_epoch_to_the_pruning_hook(tmp_path, monkeypatch):
    import stages.online.loop as loop
    from arlo_dag import DiscountedReward

    reported = []
    monkeypatch.setattr(loop, "report_epoch", lambda epoch, policy, env, n_epochs=None: reported.append(epoch))
    cls, make_env, settings = _online_cases()["GPOMDP"]
    store = Store(str(tmp_path / "c"))
    for n_epochs in (2, 4):
        reported.clear()
        block = cls(DiscountedReward("dr", n_episodes=2, batch=True, verbosity=0), "online", verbosity=0)
        block.set_param_values(n_epochs=n_epochs, **settings).learn(env=make_env(), store=store, progress=False)
    assert [r.reason for r in block.last_run.records if r.name.endswith("/train")] == ["continued from n_epochs=2"]
    assert reported == [1, 2, 3, 4]  # epochs 1-2 from the store, 3-4 trained


@pytest.mark.slow
def test_continuation_on_an_object_store_layout():
    import uuid

    store = Store(f"memory://continuation-{uuid.uuid4().hex}")  # the non-local write path (no rename)
    learn(fqi_pipeline(2), store)
    _, rec = learn(fqi_pipeline(3), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=2"
    assert stored_values(store, fqi_node(fqi_pipeline(3)).budget.family) == [1, 2, 3]


# -- which points are stored: every k-th, the run's last, the last before an early stop; no fsync ----------------
@pytest.mark.slow
def test_sparser_points_store_every_kth_and_the_last_and_equal_scratch(tmp_path, monkeypatch):
    monkeypatch.setenv("ARLO_DAG_POINT_EVERY", "3")
    store = Store(str(tmp_path / "c"))
    family = fqi_node(fqi_pipeline(7)).budget.family
    learn(fqi_pipeline(7), store)
    assert stored_values(store, family) == [3, 6, 7]  # multiples of 3 and the run's own budget
    shorter, rec = learn(fqi_pipeline(5), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=3"  # 4 was not stored: 4 and 5 refitted
    assert stored_values(store, family) == [3, 5, 6, 7]
    longer, rec = learn(fqi_pipeline(11), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=7"
    assert stored_values(store, family) == [3, 5, 6, 7, 9, 11]
    monkeypatch.delenv("ARLO_DAG_POINT_EVERY")
    for out, n in ((shorter, 5), (longer, 11)):
        scratch, _ = learn(fqi_pipeline(n), Store(str(tmp_path / f"s{n}")))
        assert np.array_equal(q_values(out), q_values(scratch))  # bitwise, whichever point it continued from


def test_point_spacing_must_be_a_positive_int(monkeypatch):
    from arlo_dag.core.errors import ArloValueError
    from arlo_dag.engine.continuation import point_every

    assert point_every() == 1
    monkeypatch.delenv("ARLO_DAG_POINT_EVERY")
    assert point_every() is None  # unset: the points worth their write
    monkeypatch.setenv("ARLO_DAG_POINT_EVERY", "0")
    with pytest.raises(ArloValueError, match="ARLO_DAG_POINT_EVERY must be an integer >= 1"):
        point_every()


class _StopAtEpoch3:
    """A trial reporter that stops the training after its third epoch, as a pruner would."""

    def report(self, epoch, policy, env, n_epochs=None):
        if epoch == 3:
            raise RuntimeError("stopped after epoch 3 (a pruner's stop, in this test)")


@pytest.mark.slow
def test_a_run_stopped_early_keeps_the_last_point_it_reached(tmp_path, monkeypatch):
    from arlo_dag import DiscountedReward
    from arlo_dag.tuners.pruning import reporting

    monkeypatch.setenv("ARLO_DAG_POINT_EVERY", "2")
    cls, make_env, settings = _online_cases()["GPOMDP"]

    def block(n_epochs):
        b = cls(DiscountedReward("dr", n_episodes=2, batch=True, verbosity=0), "online", verbosity=0)
        return b.set_param_values(n_epochs=n_epochs, **settings)

    store = Store(str(tmp_path / "c"))
    stopped = block(6)
    with pytest.raises(Exception, match="stopped after epoch 3"), reporting(_StopAtEpoch3()):
        stopped.learn(env=make_env(), store=store, progress=False)
    families = [f for d in os.listdir(store.aux_path("points")) for f in os.listdir(store.aux_path("points", d))]
    assert [stored_values(store, f) for f in families] == [[2, 3]]  # the training's: on the grid, where it stopped
    resumed = block(6)
    resumed.learn(env=make_env(), store=store, progress=False)
    assert [r.reason for r in resumed.last_run.records if r.name.endswith("/train")] == ["continued from n_epochs=3"]
    scratch = block(6)
    scratch.learn(env=make_env(), store=Store(str(tmp_path / "s")), progress=False)
    assert resumed.dict_of_evals == scratch.dict_of_evals


@pytest.mark.slow
def test_points_are_written_without_fsync(tmp_path, monkeypatch):
    from arlo_dag.engine import store_files as cache

    synced = []
    real = cache.os.fsync
    monkeypatch.setattr(cache.os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    learn(fqi_pipeline(3), Store(str(tmp_path / "on")))
    with_points = len(synced)
    synced.clear()
    monkeypatch.setenv("ARLO_DAG_NO_CONTINUATION", "1")
    learn(fqi_pipeline(3), Store(str(tmp_path / "off")))
    assert with_points == len(synced) > 0  # the 3 points add no fsync; the stage entries are still synced


@pytest.mark.slow
@pytest.mark.parametrize("double", [False, True], ids=["FQI", "DoubleFQI"])
def test_iteration_by_iteration_fit_equals_mushroom_rl_in_one_call_and_parses_once(monkeypatch, double):
    """fit_fitted_q_iterations (one FQI.fit per iteration, the dataset parsed once for all of them) gives
    bitwise the Q-function of MushroomRL's own fit with all the iterations in one call."""
    import mushroom_rl.utils.dataset as mushroom_dataset
    from mushroom_rl.algorithms.value import FQI, DoubleFQI
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter
    from sklearn.ensemble import ExtraTreesRegressor

    from stages.common.budget_state import fit_fitted_q_iterations

    mdp = car().info
    rng = np.random.default_rng(1)
    states = rng.uniform([-1.0, -3.0], [1.0, 3.0], size=(300, 2))
    actions = rng.integers(2, size=(300, 1))
    next_states = np.clip(states + rng.normal(0, 0.1, size=states.shape), -1, 1)
    dataset = [(s, a, float(s[0] > 0.5), ss, bool(s[0] > 0.9), False)
               for s, a, ss in zip(states, actions, next_states)]

    def agent():
        cls = DoubleFQI if double else FQI
        params = {"input_shape": (2,), "n_actions": 2, "output_shape": (1,), "n_estimators": 3, "random_state": 0}
        return cls(mdp, EpsGreedy(epsilon=Parameter(0)), ExtraTreesRegressor, n_iterations=6,
                   approximator_params=params, quiet=True)

    np.random.seed(3)
    whole = agent()
    whole.fit(dataset)
    calls = []
    original = mushroom_dataset.parse_dataset
    monkeypatch.setattr(mushroom_dataset, "parse_dataset", lambda *a, **k: calls.append(1) or original(*a, **k))
    np.random.seed(3)
    stepped = fit_fitted_q_iterations(agent(), dataset, 6, None)
    kw = [{"idx": i} for i in range(2)] if double else [{}]
    for k in kw:
        assert np.array_equal(whole.approximator.predict(STATES, **k), stepped.approximator.predict(STATES, **k))
    if not double:  # FQI: parsed once; DoubleFQI parses its two halves at each call, as before (its own import)
        assert len(calls) == 1


# -- what a point holds: the least that continues bitwise -----------------------------------------------------------
def _point_state(store, family, value):
    from arlo_dag.engine.continuation import point_key
    from arlo_dag.engine.point_sink import decode_state

    files, manifest = store.get(point_key(family, value))
    return decode_state(files), sum(len(b) for b in files.values()), manifest["meta"]


@pytest.mark.slow
@pytest.mark.parametrize("double", [False, True], ids=["FQI", "DoubleFQI"])
def test_fqi_points_hold_the_next_targets_not_the_forest(tmp_path, double):
    from arlo_dag.engine.continuation import Onward, point_key

    store = Store(str(tmp_path / "c"))
    out, _ = learn(fqi_pipeline(3, double=double, n_samples=300), store)
    family = fqi_node(fqi_pipeline(3, double=double, n_samples=300)).budget.family
    state, size, meta = _point_state(store, family, 2)
    assert isinstance(state, Onward) and sorted(state.state) == ["rng", "targets"]
    targets = state.state["targets"]
    assert [t.shape for t in targets] == ([(150,), (150,)] if double else [(300,)])  # one float per sample
    assert size < 20_000 and meta["continuation"]["onward"] is True and meta["continuation"]["value"] == 2
    files = store.manifest(point_key(family, 2))["files"]  # no pickle: JSON, the arrays in .npz, torch's in safetensors
    assert "state.json" in files and {f["format"] for f in files.values()} <= {"json", "npz", "safetensors"}
    # the targets are the ones iteration 3 fitted: recomputed from the Q-function of 2 (a run of budget 2)
    assert np.all(np.isfinite(np.concatenate(targets)))
    assert os.listdir(store.aux_path("points", family[:2], family)) and all(
        n.endswith(".onward") for n in os.listdir(store.aux_path("points", family[:2], family)))


@pytest.mark.slow
def test_a_stateful_regressor_keeps_the_whole_agent_and_continues_bitwise(tmp_path):
    """'q_regressor' fits one multi-output forest on its own previous predictions: its point holds the agent."""
    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(2, regressor_type="q_regressor"), store)
    family = fqi_node(fqi_pipeline(2, regressor_type="q_regressor")).budget.family
    state, _size, meta = _point_state(store, family, 2)
    assert sorted(state) == ["agent", "rng"] and meta["continuation"]["onward"] is False
    pipe = fqi_pipeline(2, regressor_type="q_regressor")
    [why] = [e for e in explain_plan(pipe.plan(env=car()), store, "cont") if e.name == "1:fqi"]
    assert why.status == "hit"
    longer, rec = learn(fqi_pipeline(4, regressor_type="q_regressor"), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=2"
    shorter, rec = learn(fqi_pipeline(3, regressor_type="q_regressor"), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=3"  # a whole point serves its own budget
    for out, n in ((longer, 4), (shorter, 3)):
        scratch, _ = learn(fqi_pipeline(n, regressor_type="q_regressor"), Store(str(tmp_path / f"s{n}")))
        assert np.array_equal(q_values(out), q_values(scratch))


def test_which_regressors_fit_afresh():
    from mushroom_rl.approximators import Regressor
    from sklearn.ensemble import ExtraTreesRegressor
    from sklearn.neural_network import MLPRegressor
    from xgboost import XGBRegressor

    from stages.common.approximators import MultiOutputQRegressor, ShapeFreeRegressor
    from stages.common.budget_state import fits_afresh

    def q(cls, n_models=None, **params):
        return Regressor(cls, input_shape=(2,), n_actions=2, output_shape=(1,), n_models=n_models, **params)

    assert fits_afresh(q(ExtraTreesRegressor, n_estimators=2))
    assert fits_afresh(q(ExtraTreesRegressor, n_models=2, n_estimators=2))  # DoubleFQI's ensembles
    assert fits_afresh(q(ShapeFreeRegressor, model_class=XGBRegressor, n_estimators=2))
    assert not fits_afresh(q(ExtraTreesRegressor, n_estimators=2, warm_start=True))
    assert not fits_afresh(q(MLPRegressor, warm_start=True))
    multi = Regressor(MultiOutputQRegressor, input_shape=(2,), n_actions=2, output_shape=(2,),
                      model_class=ExtraTreesRegressor, n_estimators=2)
    assert not fits_afresh(multi)


# -- which points are written: those worth their write (measured), off the stage's thread ---------------------------
@pytest.mark.slow
def test_by_default_a_point_costlier_to_write_than_to_refit_is_skipped(tmp_path, monkeypatch):

    monkeypatch.delenv("ARLO_DAG_POINT_EVERY")
    family = fqi_node(fqi_pipeline(6)).budget.family
    monkeypatch.setattr(point_sink, "write_seconds", lambda store, n_bytes: 60.0)  # a very slow store
    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(6), store)
    assert stored_values(store, family) == [1]  # the first is written (its serialisation is measured), no other
    monkeypatch.setattr(point_sink, "write_seconds", lambda store, n_bytes: 0.0)  # a free one
    longer, rec = learn(fqi_pipeline(9), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=1"
    assert stored_values(store, family) == list(range(1, 10))
    scratch, _ = learn(fqi_pipeline(9), Store(str(tmp_path / "s")))
    assert np.array_equal(q_values(longer), q_values(scratch))


@pytest.mark.slow
def test_the_write_cost_is_measured_per_store(tmp_path, monkeypatch):

    monkeypatch.delenv("ARLO_DAG_POINT_EVERY")
    store = Store(str(tmp_path / "c"))
    assert point_sink.write_seconds(store, 1000) is None  # nothing measured yet: points are written
    learn(fqi_pipeline(3), store)
    small = point_sink.write_seconds(store, 1000)
    assert small is not None and 0 < small < 5
    assert point_sink.write_seconds(store, 10 * 2**20) is None  # no large write measured


def test_points_are_written_off_a_synchronous_runs_thread_and_waited_for(tmp_path, monkeypatch):
    """A Dask stage task writes its entries synchronously: its points go to a writer thread of their own,
    and finish() returns once they are committed."""
    import threading
    from types import SimpleNamespace

    from arlo_dag.engine import continuation
    from arlo_dag.engine.writer import PendingWrites

    store = Store(str(tmp_path / "c"))
    threads = []
    real_put = Store.put
    monkeypatch.setattr(Store, "put", lambda self, *a, **k: (threads.append(threading.current_thread().name),
                                                           time.sleep(0.2), real_put(self, *a, **k))[-1])
    budget = continuation.Budget(name="n_iterations", value=2, family="f" * 64)
    node = SimpleNamespace(budget=budget, key="k" * 64, force=False, label="fqi", pipeline="p")
    prepared = continuation.prepare(node, store, writes=PendingWrites(background=False))
    assert prepared.note == "" and prepared.resume_from is None
    context = StageContext(store=store, checkpoint=prepared.checkpoint)
    t = time.perf_counter()
    continuation.offer_point(context, 1, {"x": 1})
    continuation.offer_point(context, 2, continuation.onward({"x": 2}))
    assert time.perf_counter() - t < 0.15  # the stage did not wait for the writes
    continuation.finish(context)
    assert threads and all(n.startswith("arlo-store-writer") for n in threads)
    assert stored_values(store, budget.family) == [1, 2]
    later = continuation.Budget(name="n_iterations", value=2, family=budget.family)
    assert continuation.latest_point(store, later).value == 1  # the onward point at 2 serves budgets above 2
    assert continuation.latest_point(store, continuation.Budget("n_iterations", 3, budget.family)).state == {"x": 2}


@pytest.mark.slow
def test_a_point_that_cannot_be_written_does_not_fail_the_run(tmp_path, monkeypatch):
    import warnings

    from arlo_dag.core.errors import CacheError

    real_put = Store.put

    def put(self, key, files, meta=None, durable=True):
        if not durable:
            raise CacheError("disk full (in this test)")
        return real_put(self, key, files, meta=meta, durable=durable)

    monkeypatch.setattr(Store, "put", put)
    store = Store(str(tmp_path / "c"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the writer names the entries it could not store
        out, rec = learn(fqi_pipeline(3), store)
    assert rec["1:fqi"].status == "miss" and stored_values(store, fqi_node(fqi_pipeline(3)).budget.family) == []
    monkeypatch.setattr(Store, "put", real_put)
    scratch, _ = learn(fqi_pipeline(3), Store(str(tmp_path / "s")))
    assert np.array_equal(q_values(out), q_values(scratch))


@pytest.mark.slow
def test_the_targets_after_the_last_iteration_are_computed_only_for_a_point_to_store(tmp_path, monkeypatch):
    import stages.common.budget_state as budget_state

    calls = []
    real = budget_state._next_targets
    monkeypatch.setattr(budget_state, "_next_targets", lambda *a: calls.append(1) or real(*a))
    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(4), store)
    assert len(calls) == 4  # after iterations 1-3 for the next fit, after 4 for the point at 4
    calls.clear()
    shorter, rec = learn(fqi_pipeline(3), store)
    assert rec["1:fqi"].reason == "continued from n_iterations=2" and calls == []  # the point at 3 is stored
    monkeypatch.setenv("ARLO_DAG_NO_CONTINUATION", "1")
    learn(fqi_pipeline(2), Store(str(tmp_path / "off")))
    assert len(calls) == 1  # no point is stored: only the targets iteration 2 fits
    scratch, _ = learn(fqi_pipeline(3), Store(str(tmp_path / "s")))
    assert np.array_equal(q_values(shorter), q_values(scratch))


def test_a_replay_memory_is_written_without_its_empty_slots_and_samples_the_same():
    import cloudpickle
    from mushroom_rl.utils.replay_memory import ReplayMemory

    import stages.common.budget_state  # noqa: F401 - registers the replay memory's point reducer (as the online stages do)

    rng = np.random.default_rng(0)
    memory = ReplayMemory(10, 100_000)
    memory.add([(rng.normal(size=3), np.array([int(rng.integers(2))]), float(rng.normal()), rng.normal(size=3),
                 bool(rng.random() < 0.1), bool(rng.random() < 0.1)) for _ in range(300)])
    compact = point_sink.dumps({"memory": memory})
    assert len(compact) < len(cloudpickle.dumps(memory)) / 10  # no 100,000 Nones per field
    back = cloudpickle.loads(compact)["memory"]
    assert back.size == memory.size == 300 and len(back._states) == 100_000 and back._states[300] is None
    assert [type(back._rewards[0]), type(back._absorbing[0])] == [float, bool]
    np.random.seed(1)
    expected = memory.get(32)
    np.random.seed(1)
    for a, b in zip(expected, back.get(32), strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    full = ReplayMemory(1, 50)
    full.add([(np.full(2, i, float), np.array([0]), 1.0, np.zeros(2), False, False) for i in range(70)])  # wrapped
    again = cloudpickle.loads(point_sink.dumps(full))
    assert again._full and again._idx == full._idx == 20
    assert all(np.array_equal(a, b) for a, b in zip(again._states, full._states, strict=True))


def test_an_itemised_list_is_written_once_item_by_item(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from arlo_dag.engine import continuation

    store = Store(str(tmp_path / "c"))
    puts = []
    real_put = Store.put
    monkeypatch.setattr(Store, "put", lambda self, key, files, **kw: (puts.append(kw["meta"]), real_put(
        self, key, files, **kw))[-1])
    family = "e" * 64

    def run(budget, offers):
        node = SimpleNamespace(budget=continuation.Budget("n_epochs", budget, family), key="k" * 64, force=False,
                               label="online/train", pipeline="p")
        prepared = continuation.prepare(node, store)
        context = StageContext(store=store, checkpoint=prepared.checkpoint, resume_from=prepared.resume_from)
        found = continuation.resume_point(context)
        for value, items in offers:
            continuation.offer_point(context, value, {"points": continuation.itemised(items), "n": value})
        continuation.finish(context)
        return found

    assert run(2, [(1, ["p0", "p1"]), (2, ["p0", "p1", "p2"])]) is None
    items = [m["continuation"]["index"] for m in puts if "item" in m["continuation"]]
    assert items == [0, 1, 2]  # each item once, not again with the point at 2
    found = run(3, [(3, ["p0", "p1", "p2", "p3"])])
    assert found.value == 2 and found.state == {"points": ["p0", "p1", "p2"], "n": 2} and found.items == {"points": 3}
    assert [m["continuation"]["index"] for m in puts if "item" in m["continuation"]] == [0, 1, 2, 3]
    store.delete(continuation.item_key(family, "points", 1))
    gone = continuation.latest_point(store, continuation.Budget("n_epochs", 9, family))
    assert gone is None  # every point refers to item 1: none can be rebuilt


@pytest.mark.slow
def test_online_points_hold_the_training_not_every_earlier_policy(tmp_path):
    from arlo_dag import DiscountedReward
    from arlo_dag.engine.continuation import item_key

    cls, make_env, settings = _online_cases()["GPOMDP"]
    block = cls(DiscountedReward("dr", n_episodes=2, batch=True, verbosity=0), "online", verbosity=0)
    block.set_param_values(n_epochs=3, **settings)
    store = Store(str(tmp_path / "c"))
    block.learn(env=make_env(), store=store, progress=False)
    families = [f for d in os.listdir(store.aux_path("points")) for f in os.listdir(store.aux_path("points", d))]
    [(family, state)] = [(f, s) for f in families for s in [_point_state(store, f, 3)[0]] if "run" in s]
    assert type(state["points"]).__name__ == "ItemRefs" and state["points"].n == 4  # untrained + 3 epochs
    assert all(store.contains(item_key(family, "points", i)) for i in range(4))
    assert not store.contains(item_key(family, "points", 4))


@pytest.mark.slow
def test_marker_path_names_a_points_index_marker_from_its_entry(tmp_path):
    from arlo_dag.engine.continuation import marker_path, point_key

    store = Store(str(tmp_path / "c"))
    learn(fqi_pipeline(2), store)
    family = fqi_node(fqi_pipeline(2)).budget.family
    meta = store.get(point_key(family, 2))[1]["meta"]["continuation"]
    assert os.path.exists(marker_path(store, meta)) and marker_path(store, meta).endswith("/2.onward")
    assert marker_path(store, {"family": family, "item": "points", "index": 0}) is None
