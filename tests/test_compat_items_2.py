"""Issue 9, items 9-14 and §13.1's construct_policy: a tuner's n_jobs, ARLO's heatmap keyword, unknown
algo_params keys, Integer.mutate on small values, AutoModelGeneration cached in a pipeline, the run
directory's saved agents, dates and load_tuning()."""

import json
import os
import socket

import numpy as np
import pytest

from arlo_dag import (
    ArloTypeError,
    ArloValueError,
    AutoModelGeneration,
    BasePolicy,
    Capabilities,
    Categorical,
    Integer,
    LoadSameEnv,
    LoadUniformSubSampleWithReplacementAndEnv,
    OfflineRLPipeline,
    Real,
    SerialExecutor,
    TunerGenetic,
    TunerOptuna,
    load_tuning,
)
from arlo_dag.blocks.kinds import ModelGeneration
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_fqi, tunable_offline_pipeline
from tests.score_toys import ScoreBlock as _ScoreBlock  # noqa: E402
from tests.score_toys import ScoreMetric as _ScoreMetric  # noqa: E402
from tests.score_toys import score_stage as _score_stage  # noqa: E402


def _score_tuner(cls, tmp_path, name="t", **kw):
    metric = _ScoreMetric(obj_name="score")
    kw = {"progress": False, "verbosity": 0, "n_holdout_seeds": 0, "create_heatmap": False, **kw}
    return cls(block_to_opt=_ScoreBlock(eval_metric=metric, obj_name="score_block"), eval_metric=metric,
               input_loader=LoadSameEnv("e"), obj_name=name, run_dir=str(tmp_path / name), **kw)


@pytest.fixture(scope="module")
def car_data():
    gen = tunable_offline_pipeline(car_on_hill_metric(2), n_samples=200).list_of_block_objects[0]
    return gen.learn(env=car_on_hill_env(), store=False, executor=SerialExecutor(progress=False)).train_data


# -- item 9: n_jobs -----------------------------------------------------------------------------------------------
def _fqi_optuna(tmp_path, name, **kw):
    metric = car_on_hill_metric(2)
    return TunerOptuna(block_to_opt=tunable_fqi(metric, name="fqi", n_iterations=(2, 1, 3)), eval_metric=metric,
                       input_loader=LoadUniformSubSampleWithReplacementAndEnv("sub", single_split_length=150),
                       obj_name=name, sampler="RANDOM", n_holdout_seeds=0, run_dir=str(tmp_path / name),
                       verbosity=0, progress=False, create_heatmap=False, **kw)


def test_item9_n_jobs_runs_trials_on_that_many_worker_processes(tmp_path, car_data):
    tuner = _fqi_optuna(tmp_path, "par", n_trials=4, n_jobs=2)
    best, best_eval = tuner.tune(train_data=car_data, env=car_on_hill_env(), store=str(tmp_path / "store"))
    assert best is not None and np.isfinite(best_eval)
    df = tuner.trials_dataframe()
    assert len(df) == 4 and set(df.status) == {"complete"}
    me = f"{socket.gethostname()}:{os.getpid()}"
    workers = set(df.worker)
    assert me not in workers  # not run in this process
    assert len(workers) == 2  # two different worker processes
    assert isinstance(tuner.executor, SerialExecutor)  # the LocalCluster was closed and dropped


def test_item9_n_jobs_1_runs_in_this_process(tmp_path):
    tuner = _score_tuner(TunerOptuna, tmp_path, n_trials=2, sampler="RANDOM")
    tuner.tune(env=car_on_hill_env(), store=False)
    assert set(tuner.trials_dataframe().worker) == {f"{socket.gethostname()}:{os.getpid()}"}


# -- item 10: create_explanatory_heatmap ---------------------------------------------------------------------------
@pytest.mark.parametrize("cls", [TunerOptuna, TunerGenetic])
def test_item10_arlo_heatmap_keyword_is_an_alias(tmp_path, cls):
    metric = _ScoreMetric(obj_name="score")
    block = _ScoreBlock(eval_metric=metric, obj_name="b")

    def make(**kw):
        return cls(block_to_opt=block, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="h",
                   run_dir=str(tmp_path / "h"), **kw)

    assert make().create_heatmap is True  # the reference's tune() always draws it
    off = make(create_explanatory_heatmap=False)
    assert off.create_heatmap is False and off.create_explanatory_heatmap is False
    assert make(create_explanatory_heatmap=True).create_heatmap is True
    assert make(create_heatmap=False, create_explanatory_heatmap=False).create_heatmap is False
    with pytest.raises(ArloValueError, match="create_explanatory_heatmap"):
        make(create_heatmap=True, create_explanatory_heatmap=False)
    with pytest.raises(ArloTypeError, match="create_explanatory_heatmap"):
        make(create_explanatory_heatmap="yes")
    assert callable(off.create_explanatory_heatmap_hyperparameters)
    with pytest.raises(ArloValueError, match="tune"):
        off.create_explanatory_heatmap_hyperparameters()  # before tune(): nothing to draw from


def test_item10_alias_false_draws_no_heatmap(tmp_path):
    tuner = _score_tuner(TunerOptuna, tmp_path, n_trials=4, sampler="RANDOM", create_heatmap=None,
                         create_explanatory_heatmap=False)
    tuner.tune(env=car_on_hill_env(), store=False)
    assert not os.path.exists(os.path.join(tuner.run_dir, "heatmap_hyperparameters.html"))


# -- item 11: unknown algo_params keys -----------------------------------------------------------------------------
def test_item11_unknown_keys_are_refused_at_construction_with_close_names():
    from stages import ModelGenerationMushroomOnlineDQN, ModelGenerationMushroomOnlineSAC

    metric = car_on_hill_metric(1)
    with pytest.raises(ArloValueError) as err:
        ModelGenerationMushroomOnlineSAC(eval_metric=metric, obj_name="sac", algo_params={
            "actor_lrr": Real(hp_name="actor_lrr", current_actual_value=1e-3, obj_name="x")})
    msg = str(err.value)
    assert "'sac'" in msg and "'actor_lrr'" in msg and "'actor_lr'" in msg
    with pytest.raises(ArloValueError, match="'policy_class'") as err:
        ModelGenerationMushroomOnlineDQN(eval_metric=metric, obj_name="dqn", algo_params={
            "policy_class": Categorical(hp_name="policy_class", current_actual_value=None, obj_name="p")})
    assert "'dqn'" in str(err.value)
    dqn = ModelGenerationMushroomOnlineDQN(eval_metric=metric, obj_name="dqn")
    params = dqn.get_params()
    params["n_epochz"] = Integer(hp_name="n_epochz", current_actual_value=1, obj_name="e")
    with pytest.raises(ArloValueError, match="did you mean 'n_epochs'"):
        dqn.set_params(params)


def test_item11_a_typo_is_refused_before_data_generation(tmp_path):
    from stages import DataGenerationRandomUniformPolicy

    metric = car_on_hill_metric(1)
    with pytest.raises(ArloValueError, match="n_sample"):
        DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name="gen", algo_params={
            "n_sample": Integer(hp_name="n_sample", current_actual_value=10, obj_name="n")})


def test_item11_pass_through_and_declared_extra_keys_still_work(car_data):
    from sklearn.ensemble import ExtraTreesRegressor

    from stages import FeatureEngineeringNystroemMap, ModelGenerationMushroomOfflineFQI

    metric = car_on_hill_metric(1)
    # FQI's extra keys are its regressor's keyword arguments, checked against the regressor (before work)
    fqi = tunable_fqi(metric)
    assert "min_samples_split" in fqi.get_params()
    bad = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi", algo_params={
        "approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor, obj_name="a"),
        "policy_class": Categorical(hp_name="policy_class", current_actual_value=None, obj_name="p")})
    with pytest.raises(ArloValueError, match="'policy_class'"):
        bad.pre_learn_check(train_data=car_data)
    # XGBoost (the default regressor) takes its own arguments beyond the defaults
    ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi", algo_params={
        "max_depth": Integer(hp_name="max_depth", current_actual_value=3, obj_name="md")})
    # a block lists optional names in extra_params
    nys = FeatureEngineeringNystroemMap(eval_metric=metric, obj_name="nys", algo_params={
        "degree": Integer(hp_name="degree", current_actual_value=2, obj_name="d")})
    assert "degree" in nys.get_params()
    with pytest.raises(ArloValueError, match="did you mean 'degree'"):
        FeatureEngineeringNystroemMap(eval_metric=metric, obj_name="nys", algo_params={
            "degre": Integer(hp_name="degre", current_actual_value=2, obj_name="d")})

    # a block that declares no defaults reads what it is given; one may declare accepts_extra_params
    class Free(ModelGeneration):
        capabilities = Capabilities(online=True, offline=True)
        stage_function = staticmethod(_score_stage)

    class Open(_ScoreBlock):
        accepts_extra_params = True

    anything = {"whatever": Integer(hp_name="whatever", current_actual_value=1, obj_name="w")}
    assert "whatever" in Free(eval_metric=metric, obj_name="free", algo_params=anything).get_params()
    assert "whatever" in Open(eval_metric=metric, obj_name="open", algo_params=anything).get_params()
    with pytest.raises(ArloValueError, match="'whatever'"):
        _ScoreBlock(eval_metric=metric, obj_name="closed", algo_params=anything)


# -- item 12: Integer.mutate -------------------------------------------------------------------------------------
def test_item12_small_integers_can_change():
    small = Integer(hp_name="k", current_actual_value=3, obj_name="k", to_mutate=True, range_of_values=[1, 10])
    seen = set()
    rng = np.random.default_rng(0)
    for _ in range(30):
        small.current_actual_value = 3
        small.mutate(first_mutation=False, rng=rng)
        assert 2 <= small.current_actual_value <= 4  # [0.8*3, 1.2*3] rounded outward
        seen.add(small.current_actual_value)
    assert len(seen) >= 2
    # from 3, repeatedly (the chain the compat test uses)
    chain = Integer(hp_name="k", current_actual_value=3, obj_name="k", to_mutate=True, range_of_values=[1, 10])
    values = set()
    for _ in range(30):
        chain.mutate(first_mutation=False)
        values.add(chain.current_actual_value)
    assert len(values) >= 2 and all(1 <= v <= 10 for v in values)


@pytest.mark.parametrize("value, low, high, allowed", [
    (0, 0, 5, {0, 1}),          # a window [0, 0]: widened by one within the range
    (1, 1, 10, {1, 2}),         # [0.8, 1.2] -> [0, 2] clipped to [1, 2]
    (10, 1, 10, {8, 9, 10}),    # [8, 12] clipped to the range
    (100, 1, 1000, set(range(80, 121))),
    (-3, -10, 0, {-4, -3, -2}),
    (5, 5, 5, {5}),             # a one-value range: nothing else to draw
])
def test_item12_window_rounds_outward_and_stays_in_range(value, low, high, allowed):
    hp = Integer(hp_name="n", current_actual_value=value, obj_name="n", to_mutate=True, range_of_values=[low, high])
    rng = np.random.default_rng(1)
    drawn = set()
    for _ in range(200):
        hp.current_actual_value = value
        hp.mutate(first_mutation=False, rng=rng)
        drawn.add(hp.current_actual_value)
    assert drawn <= allowed
    assert len(allowed) == 1 or len(drawn) > 1  # it can move whenever the range allows


# -- item 13: AutoModelGeneration is cached in a pipeline ----------------------------------------------------------
def _auto_pipeline(tmp_path, n_trials=2):
    metric = car_on_hill_metric(2)
    gen = tunable_offline_pipeline(metric, n_samples=200).list_of_block_objects[0]
    loader = LoadUniformSubSampleWithReplacementAndEnv("sub", single_split_length=150)
    tuner = TunerOptuna(block_to_opt=tunable_fqi(metric, name="f", n_iterations=(2, 1, 3)), eval_metric=metric,
                        input_loader=loader, obj_name="t", n_trials=n_trials, n_holdout_seeds=0, sampler="RANDOM",
                        run_dir=str(tmp_path / "runs" / "t"), verbosity=0, progress=False, create_heatmap=False)
    auto = AutoModelGeneration(eval_metric=metric, obj_name="auto", tuner_blocks_dict={"t": tuner}, verbosity=0)
    return OfflineRLPipeline(list_of_block_objects=[gen, auto], eval_metric=metric, obj_name="p", verbosity=0)


def test_item13_auto_model_generation_in_a_pipeline_is_cached(tmp_path):
    store = str(tmp_path / "store")
    first = _auto_pipeline(tmp_path)
    out1 = first.learn(env=car_on_hill_env(), store=store, progress=False)
    recs1 = {r.name: r for r in first.last_run.records}
    auto1 = next(r for n, r in recs1.items() if n.endswith("auto"))
    assert auto1.status == "miss" and not auto1.reason  # keyed, not 'uncached'
    again = _auto_pipeline(tmp_path)
    out2 = again.learn(env=car_on_hill_env(), store=store, progress=False)
    assert [r.status for r in again.last_run.records] == ["hit"] * len(again.last_run.records)
    assert out2.policy_eval["eval_mean"] == out1.policy_eval["eval_mean"]
    # a tuner that would give another result is another key
    changed = _auto_pipeline(tmp_path, n_trials=3)
    changed.learn(env=car_on_hill_env(), store=store, progress=False)
    statuses = {r.name: r.status for r in changed.last_run.records}
    assert [s for n, s in statuses.items() if n.endswith("auto")] == ["miss"]
    assert [s for n, s in statuses.items() if n.endswith("random_data")] == ["hit"]


# -- item 14: saved agents, dates, load_tuning ---------------------------------------------------------------------
def test_item14_genetic_agents_are_named_by_block_generation_agent_and_trial(tmp_path):
    tuner = _score_tuner(TunerGenetic, tmp_path, name="gen", n_agents=3, n_generations=2,
                         output_save_periodicity=1)
    best, best_eval = tuner.tune(env=car_on_hill_env(), store=False)
    run_dir = tuner.run_dir
    names = sorted(os.listdir(os.path.join(run_dir, "agents")))
    df = tuner.trials_dataframe()
    expected = sorted(f"{tuner.block_to_opt.obj_name}_Gen_{int(g)}_Agent_{int(a)}_trial_{int(t):05d}.pkl"
                      for g, a, t in zip(df.generation, df.agent, df.trial))
    assert names == expected and len(names) == len(df) == 5  # 3 + (3 - 1 elite kept)
    assert names[0] == "score_block_Gen_0_Agent_0_trial_00000.pkl"
    # best_performant_elitism: slot 0 of generation 1 is the elite (not re-run): offspring are agents 1, 2
    assert sorted(df[df.generation == 1].agent) == [1, 2]

    problem = json.load(open(os.path.join(run_dir, "problem.json")))
    summary = json.load(open(os.path.join(run_dir, "summary.json")))
    assert problem["created"] and problem["last_resumed"] is None
    assert summary["created"] == problem["created"] and summary["finished"] >= summary["created"]

    run = load_tuning(run_dir)
    # one naming for every tuner: param:<flat name>, '<block obj_name>.<key>' (issue 12)
    assert len(run) == 5 and {"trial", "generation", "agent", "eval_mean", "param:score_block.k",
                              "param:score_block.c"} <= set(run.trials)
    assert run.trials["agent_path"].notna().all()
    row = run.trials.iloc[3]
    agent = run.load_agent(int(row["trial"]))
    assert agent.get_params()["k"].current_actual_value == row["param:score_block.k"]
    assert agent.block_eval == row["eval_mean"]
    assert run.params[int(row["trial"])]["score_block.c"] == row["param:score_block.c"]
    assert run.summary["best_trial"] == tuner.best_trial["trial"]
    assert run.load_best_agent().get_params()["k"].current_actual_value == best.get_params()["k"].current_actual_value
    assert len(run.agents()) == 5

    # resuming keeps the creation date and records the resume
    again = _score_tuner(TunerGenetic, tmp_path, name="gen", n_agents=3, n_generations=2,
                         output_save_periodicity=1)
    again.tune(env=car_on_hill_env(), store=False)
    problem2 = json.load(open(os.path.join(run_dir, "problem.json")))
    assert problem2["created"] == problem["created"] and problem2["last_resumed"] is not None


def test_item14_optuna_agents_and_load_tuning(tmp_path):
    tuner = _score_tuner(TunerOptuna, tmp_path, name="opt", n_trials=4, sampler="RANDOM", output_save_periodicity=2)
    tuner.tune(env=car_on_hill_env(), store=False)
    run = load_tuning(tuner.run_dir)
    saved = run.agent_paths()
    # every 2nd trial, plus every new best
    assert {1, 3} <= set(saved)
    assert all(os.path.basename(p) == f"trial_{t:05d}.pkl" for t, p in saved.items())
    unsaved = sorted(set(run.trials.trial) - set(saved))
    if unsaved:
        with pytest.raises(ArloValueError, match="no saved agent"):
            run.load_agent(unsaved[0])
    with pytest.raises(ArloValueError, match="not in the trial table"):
        run.load_agent(99)
    with pytest.raises(ArloValueError, match="not a directory"):
        load_tuning(str(tmp_path / "nowhere"))
    os.makedirs(tmp_path / "empty")
    with pytest.raises(ArloValueError, match="not a tuner's run directory"):
        load_tuning(str(tmp_path / "empty"))


# -- §13.1 construct_policy -------------------------------------------------------------------------------------
def test_s13_construct_policy_builds_a_base_policy():
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter

    class Approx:
        n_actions = 2

        def predict(self, x):
            return np.tile([0.0, 1.0], (len(np.atleast_2d(x)), 1))

    block = tunable_fqi(car_on_hill_metric(1), name="fqi")
    eps = EpsGreedy(epsilon=Parameter(value=0.0))
    policy = block.construct_policy(policy=eps, regressor_type="q_regressor", approximator=Approx())
    assert isinstance(policy, BasePolicy) and policy.policy is eps and policy.regressor_type == "q_regressor"
    assert policy.obj_name == "fqi_policy" and policy.is_q_policy
    assert [int(a[0]) for a in policy.greedy_actions(np.zeros((3, 2)), np.random.default_rng(0))] == [1, 1, 1]
    with pytest.raises(ArloValueError, match="'fqi'.*regressor_type"):
        block.construct_policy(policy=eps, regressor_type="action regressor")
    with pytest.raises(ArloValueError, match="draw_action"):
        block.construct_policy(policy=object(), regressor_type="generic_regressor")
