"""Composite blocks as real nodes: the node-expansion protocol of arlo_dag.engine.dag, and the
blocks that use it (feature engineering with an env-wrap data generation, the rolling time-series metric,
automatic blocks)."""

import numpy as np
import pytest

from arlo_dag import BlockOutput, DaskExecutor, DataPreparation, DiscountedReward, Integer, stage
from arlo_dag.core.errors import ArloValueError
from arlo_dag.engine.dag import UPSTREAM, NodeSpec, PlanContext, graft_specs


def statuses(unit):
    return [r.status for r in unit.last_run.records]


def names(unit):
    return [r.name for r in unit.last_run.records]


# -- the protocol, on a toy composite block -------------------------------------------------------------------
@stage(version="1")
def scale_stage(params, data, env, seed):
    return BlockOutput(obj_name=params["name"], train_data=data.copy_with(rewards=data.get_rewards() * params["k"]),
                       env=env)


@stage(version="1")
def sum_stage(params, data, env, seed):
    """Adds the rewards of every input to its upstream's."""
    rewards = data.get_rewards() + sum(o.train_data.get_rewards() for o in params["inputs"].values())
    return BlockOutput(obj_name=params["name"], train_data=data.copy_with(rewards=rewards), env=env)


class ScaleTwiceAndSum(DataPreparation):
    """Three nodes: ``double`` and ``triple`` read what enters the block; the output adds them up."""

    is_parametrised = True

    def default_algo_params(self):
        return {"k": Integer(hp_name="k", current_actual_value=2, range_of_values=[1, 10], obj_name="k")}

    def plan_nodes(self, ctx):
        k = self.algo_params["k"].current_actual_value
        return [NodeSpec("double", scale_stage, {"name": "double", "k": k}, seed=self.seeder),
                NodeSpec("triple", scale_stage, {"name": "triple", "k": 3}, seed=self.seeder),
                NodeSpec("", sum_stage, {"name": self.obj_name}, seed=self.seeder, upstream="double",
                         inputs=("triple",))]


def _dataset(car_on_hill):
    from stages import DataGenerationRandomUniformPolicy

    gen = DataGenerationRandomUniformPolicy(eval_metric=DiscountedReward(obj_name="dr", n_episodes=1),
                                            obj_name="gen", algo_params={"n_samples": Integer(
                                                hp_name="n_samples", current_actual_value=50, obj_name="ns")})
    return gen.learn(env=car_on_hill, store=False).train_data


def _toy(k=2):
    block = ScaleTwiceAndSum(eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="toy")
    params = block.get_params()
    params["k"] = params["k"].with_value(k)
    block.set_params(params)
    return block


@pytest.mark.slow
def test_protocol_every_node_runs_is_recorded_and_hits(store, car_on_hill):
    data = _dataset(car_on_hill)
    block = _toy()
    out = block.learn(train_data=data, store=store)
    np.testing.assert_allclose(out.train_data.get_rewards(), 5 * data.get_rewards())
    assert names(block) == ["0:toy/double", "0:toy/triple", "0:toy"]
    assert statuses(block) == ["miss"] * 3
    again = _toy()
    again.learn(train_data=data, store=store)
    assert statuses(again) == ["hit"] * 3
    changed = _toy(k=4)  # only 'double' and what reads it change
    out = changed.learn(train_data=data, store=store)
    assert statuses(changed) == ["miss", "hit", "miss"]
    np.testing.assert_allclose(out.train_data.get_rewards(), 7 * data.get_rewards())


def test_protocol_keys_cover_every_upstream(store, car_on_hill):
    from arlo_dag.engine.run import plan_blocks

    data = _dataset(car_on_hill)
    plan = plan_blocks([_toy()], train_data=data)
    out = plan.node("0:toy")
    assert out.upstream == "0:toy/double" and out.inputs == {"triple": "0:toy/triple"}
    assert out.key_parts["upstream"] == [plan.node("0:toy/double").key, plan.node("0:toy/triple").key]
    assert plan.block_outputs == ("0:toy",)
    assert [n.block_name for n in plan.nodes] == ["toy"] * 3


def test_recompute_by_block_name_forces_every_node_of_the_block(store, car_on_hill):
    data = _dataset(car_on_hill)
    _toy().learn(train_data=data, store=store)
    again = _toy()
    again.learn(train_data=data, store=store, recompute=["toy"])
    assert statuses(again) == ["forced"] * 3
    one = _toy()
    one.learn(train_data=data, store=store, recompute=["0:toy/triple"])  # a node, and what reads it
    assert statuses(one) == ["hit", "forced", "forced"]


@pytest.mark.slow
@pytest.mark.dask
def test_protocol_on_dask(store, car_on_hill):
    data = _dataset(car_on_hill)
    with DaskExecutor(n_workers=1) as ex:
        block = _toy()
        out = block.learn(train_data=data, store=store, executor=ex)
        assert statuses(block) == ["miss"] * 3
    np.testing.assert_allclose(out.train_data.get_rewards(), 5 * data.get_rewards())


def test_protocol_refuses_malformed_specs(car_on_hill):
    data = _dataset(car_on_hill)

    class Bad(ScaleTwiceAndSum):
        def plan_nodes(self, ctx):
            return [NodeSpec("", sum_stage, {"name": "x"}, seed=1, upstream="nowhere")]

    bad = Bad(eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="bad")
    with pytest.raises(ArloValueError, match="nowhere"):
        bad.learn(train_data=data, store=False)


def test_graft_specs_reroots_another_blocks_nodes():
    specs = [NodeSpec("a", scale_stage, {}, seed=1), NodeSpec("", sum_stage, {}, seed=1, upstream="a",
                                                                   inputs=(UPSTREAM,))]
    grafted = graft_specs(specs, "w0", upstream="env")
    assert [(s.name, s.upstream, s.inputs) for s in grafted] == [("w0/a", "env", ()), ("w0", "w0/a", ("env",))]
    with pytest.raises(ArloValueError):
        PlanContext(pipeline_type="sideways")


# -- the pipeline type is passed in, never written from outside ----------------------------------------
def test_standalone_feature_engineering_identity_learns_on_a_dataset(car_on_hill, store):
    from stages import FeatureEngineeringIdentity

    data = _dataset(car_on_hill)
    fe = FeatureEngineeringIdentity(eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="fe")
    assert fe.pipeline_type == "online"  # its default: it works online
    out = fe.learn(train_data=data, store=store)
    assert out.train_data is data or out.train_data == data
    assert fe.is_learn_successful and statuses(fe) == ["miss"]
    assert fe.pipeline_type == "online"  # the run did not write it
    assert fe.learn(env=car_on_hill, store=False).env is not None  # and online on an environment


def test_pipeline_type_is_assigned_as_in_arlo_scripts_and_in_pipeline_binds_a_copy():
    from stages import FeatureEngineeringIdentity

    fe = FeatureEngineeringIdentity(eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="fe")
    bound = fe.in_pipeline("offline")
    assert bound is not fe and bound.pipeline_type == "offline" and fe.pipeline_type == "online"
    assert bound.in_pipeline("offline") is bound
    with pytest.raises(ArloValueError, match="pipeline_type"):
        fe.in_pipeline("batch")
    fe.pipeline_type = "offline"  # ARLO's Dam script, before a standalone learn()
    assert fe.pipeline_type == "offline" and fe.bound_pipeline_type == "offline"
    with pytest.raises(ArloValueError, match="'online' or 'offline'"):
        fe.pipeline_type = "batch"
    assert fe.pipeline_type == "offline"


def test_a_pipeline_passes_its_type_to_its_blocks(car_on_hill, store):
    from arlo_dag import OfflineRLPipeline
    from stages import FeatureEngineeringIdentity

    data = _dataset(car_on_hill)
    fe = FeatureEngineeringIdentity(eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="fe")
    pipe = OfflineRLPipeline(list_of_block_objects=[fe], eval_metric=fe.eval_metric, obj_name="p")
    assert pipe.plan(train_data=data).nodes[0].name == "0:fe"
    pipe.learn(train_data=data, store=store, progress=False)
    assert fe.pipeline_type == "online" and fe.is_learn_successful  # the block itself is untouched


# -- feature engineering that wraps an environment is a data-generation node + a feature node -----------
@pytest.mark.slow
def test_env_wrap_feature_block_has_a_data_generation_node_reused_by_another_pipeline(store):
    from arlo_dag import OnlineRLPipeline
    from stages import NystroemObservationWrapper, SelectedStateFeaturesWrapper
    from tests.stages.test_feature_engineering import RelevantAndNoiseEnv, gen_block, nystroem, small_rfs

    env = RelevantAndNoiseEnv(n_noise=3)
    first = OnlineRLPipeline(list_of_block_objects=[nystroem("fe", data_gen_block_for_env_wrap=gen_block(
        150, name="wrap_gen"))], eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="one")
    out = first.learn(env=env, store=store, progress=False)
    assert names(first) == ["0:fe/data_gen", "0:fe"] and statuses(first) == ["miss", "miss"]
    assert first.last_run.records[0].label == "DataGenerationRandomUniformPolicy(wrap_gen)"
    assert out.env.factory is NystroemObservationWrapper
    drawn = first.last_run.outputs["0:fe/data_gen"].train_data
    assert len(drawn) == 150
    # another feature block (another class, another name) drawing the same data: the data-generation node hits
    second = OnlineRLPipeline(list_of_block_objects=[small_rfs("rfs", data_gen_block_for_env_wrap=gen_block(
        150, name="wrap_gen"))], eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="two")
    out2 = second.learn(env=env, store=store, progress=False)
    assert names(second) == ["0:rfs/data_gen", "0:rfs"] and statuses(second) == ["hit", "miss"]
    assert out2.env.factory is SelectedStateFeaturesWrapper
    assert second.last_run.outputs["0:rfs/data_gen"].train_data == drawn
    # a different data generation is a different node
    third = OnlineRLPipeline(list_of_block_objects=[small_rfs("rfs", data_gen_block_for_env_wrap=gen_block(
        120, name="wrap_gen"))], eval_metric=DiscountedReward(obj_name="dr", n_episodes=1), obj_name="three")
    third.learn(env=env, store=store, progress=False)
    assert statuses(third) == ["miss", "miss"]


def test_feature_block_on_a_dataset_has_no_data_generation_node(store):
    from tests.stages.test_feature_engineering import dataset, nystroem

    block = nystroem("fe")
    block.learn(train_data=dataset(200), store=store)
    assert names(block) == ["0:fe"]
    # the reference's direct methods run through the engine too (the data-generation node included)
    from tests.stages.test_feature_engineering import RelevantAndNoiseEnv, gen_block

    wrapped = nystroem("fe", data_gen_block_for_env_wrap=gen_block(100))._feature_engineer_env(RelevantAndNoiseEnv())
    assert wrapped.factory.__name__ == "NystroemObservationWrapper"


def test_feature_stage_called_outside_a_plan_says_so(car_on_hill):
    from stages import nystroem_stage

    with pytest.raises(ArloValueError, match="data-generation node"):
        nystroem_stage({"block_obj_name": "fe", "n_components": 3}, None, car_on_hill.to_spec(), 0)


# -- the rolling time-series metric is one learn node and one evaluation node per window -----------------
def _rolling_pipeline(n_evaluations=2, n_estimators_note=3):
    from arlo_dag import OfflineRLPipeline, TimeSeriesRollingAverageDiscountedReward
    from tests.blocks.test_metrics import fqi, gen

    ts = TimeSeriesRollingAverageDiscountedReward("ts", n_episodes_train=10, n_evaluations=n_evaluations,
                                                  n_episodes_eval=3, data_gen_block=gen(100), verbosity=0)
    return OfflineRLPipeline([gen(100), fqi(n_estimators_note, ts)], eval_metric=ts, obj_name="p", verbosity=0), ts


@pytest.mark.slow
def test_rolling_metric_windows_are_nodes_and_a_rerun_hits_them_all(store):
    from tests.blocks.test_metrics import SeriesEnv, fqi

    pipe, ts = _rolling_pipeline()
    env = SeriesEnv("series")
    SeriesEnv.starts = []  # a class-level record of the starts: part of the environment's fingerprint
    out = pipe.learn(env=env, store=store, progress=False)
    expected = ["0:gen", "1:fqi"]
    for i in range(2):
        expected += [f"2:evaluate/window_{i}/env", f"2:evaluate/window_{i}/data", f"2:evaluate/window_{i}/learn",
                     f"2:evaluate/window_{i}"]
    assert names(pipe) == [*expected, "2:evaluate"]
    assert set(statuses(pipe)) == {"miss"}
    labels = {r.name: r.label for r in pipe.last_run.records}
    assert labels["2:evaluate/window_1/learn"] == "ModelGenerationMushroomOfflineFQI(fqi/window_1)"
    assert labels["2:evaluate/window_0/data"] == "DataGenerationRandomUniformPolicy(gen/window_0)"
    # the windows learn on different data (growing training windows) and evaluate on their own steps
    w0, w1 = (pipe.last_run.outputs[f"2:evaluate/window_{i}"] for i in range(2))
    assert w0.extras["bounds"] == (0, 50, 51, 66) and w1.extras["bounds"] == (0, 65, 66, 81)
    assert len(out.policy_eval["per_episode"]) == 2
    assert out.policy_eval["eval_mean"] == pytest.approx(np.mean([w0.policy_eval["eval_mean"],
                                                                  w1.policy_eval["eval_mean"]]))
    # the same as the direct evaluate() (which runs the same window nodes without a cache)
    direct = ts.evaluate(None, block=fqi(3, ts), env=env)
    assert direct == pytest.approx(out.policy_eval["eval_mean"]) and ts.windows == [(0, 50, 51, 66), (0, 65, 66, 81)]
    again, _ = _rolling_pipeline()
    SeriesEnv.starts = []
    out2 = again.learn(env=env, store=store, progress=False)
    assert statuses(again) == ["hit"] * len(expected + [""])
    assert out2.policy_eval == out.policy_eval
    # one more window: the first two windows' nodes are reused
    more, _ = _rolling_pipeline(n_evaluations=3)
    SeriesEnv.starts = []
    more.learn(env=env, store=store, progress=False)
    status = dict(zip(names(more), statuses(more)))
    assert all(status[n] == "hit" for n in expected)
    assert status["2:evaluate/window_2/learn"] == "miss" and status["2:evaluate"] == "miss"


# -- an automatic block is its tuners' nodes plus a selection node ---------------------------------------
def _auto_pipeline(tmp_path, n_trials=2, names=("small", "big")):
    from arlo_dag import AutoModelGeneration, LoadUniformSubSampleWithReplacementAndEnv, OfflineRLPipeline, TunerOptuna
    from pipelines.tune_problems import car_on_hill_metric, tunable_fqi, tunable_offline_pipeline

    metric = car_on_hill_metric(2)
    gen = tunable_offline_pipeline(metric, n_samples=200).list_of_block_objects[0]
    ranges = {"small": (2, 1, 3), "big": (6, 4, 8)}
    tuners = {n: TunerOptuna(block_to_opt=tunable_fqi(metric, name=n, n_iterations=ranges[n]), eval_metric=metric,
                             input_loader=LoadUniformSubSampleWithReplacementAndEnv("sub", single_split_length=150),
                             obj_name=n, n_trials=n_trials, n_holdout_seeds=0, sampler="RANDOM",
                             run_dir=str(tmp_path / "runs" / n), verbosity=0, progress=False, create_heatmap=False)
              for n in names}
    auto = AutoModelGeneration(eval_metric=metric, obj_name="auto", tuner_blocks_dict=tuners, verbosity=0)
    return OfflineRLPipeline(list_of_block_objects=[gen, auto], eval_metric=metric, obj_name="p", verbosity=0), auto


@pytest.mark.slow
def test_automatic_block_is_tuner_nodes_and_a_selection_node(tmp_path):
    from pipelines.tune_problems import car_on_hill_env

    store = str(tmp_path / "store")
    pipe, auto = _auto_pipeline(tmp_path)
    out = pipe.learn(env=car_on_hill_env(), store=store, progress=False)
    gen_name = pipe.list_of_block_objects[0].obj_name
    assert names(pipe) == [f"0:{gen_name}", "1:auto/tuner_small", "1:auto/tuner_big", "1:auto", "2:evaluate"]
    assert set(statuses(pipe)) == {"miss"}
    tuned = {n: pipe.last_run.outputs[f"1:auto/tuner_{n}"].extras["agent_eval"] for n in ("small", "big")}
    best = max(tuned, key=tuned.get)  # DiscountedReward: higher is better
    assert auto.best_tuner_name == best and auto.best_tuned_eval == tuned[best]  # kept by take_output
    assert out.policy is not None and out.policy_eval is not None
    again, _ = _auto_pipeline(tmp_path)
    again.learn(env=car_on_hill_env(), store=store, progress=False)
    assert statuses(again) == ["hit"] * 5
    # another tuner setting recomputes that tuner's node and the selection, not the other tuner
    changed, _ = _auto_pipeline(tmp_path, names=("small", "big"), n_trials=3)
    changed.learn(env=car_on_hill_env(), store=store, progress=False)
    assert statuses(changed)[:1] == ["hit"] and set(statuses(changed)[1:]) == {"miss"}


def test_selection_keeps_the_earlier_of_tied_tuners_and_says_why_none_succeeded():
    from arlo_dag.core.errors import StageError
    from arlo_dag.tuners.auto_nodes import TunerOutcome, select_best, selection_stage

    metric = DiscountedReward(obj_name="dr", n_episodes=1)
    a, b = TunerOutcome("a", agent="A", agent_eval=1.0), TunerOutcome("b", agent="B", agent_eval=1.0)
    assert select_best(metric, [a, b]) is a
    assert select_best(metric, [TunerOutcome("x", skipped="no"), b]) is b
    assert select_best(metric, [TunerOutcome("x", skipped="no")]) is None
    inputs = {"tuner_x": BlockOutput("x", extras={"tuner_name": "x", "agent": None, "agent_eval": None,
                                                  "skipped": "its metric and input loader are not consistent",
                                                  "failed": ""})}
    with pytest.raises(StageError, match="not consistent"):
        selection_stage({"inputs": inputs, "metric": metric, "owner": "AutoModelGeneration 'auto'", "kind": "x",
                         "pipeline_type": "offline", "block_obj_name": "auto"}, None, None, 0)


# -- the framework never imports its library; the library registers its defaults -----------------------
@pytest.mark.slow
def test_framework_imports_neither_stages_nor_pipelines():
    import ast
    import pathlib

    import arlo_dag

    root = pathlib.Path(arlo_dag.__file__).parent
    bad = []
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names_ = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else []
            bad += [f"{path.relative_to(root)}: {n}" for n in names_ if n.split(".")[0] in ("stages", "pipelines")]
            if isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
                    "import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant):
                if str(node.args[0].value).split(".")[0] in ("stages", "pipelines"):
                    bad.append(f"{path.relative_to(root)}: imports {node.args[0].value!r} dynamically")
    assert bad == []


def test_default_tuners_come_from_the_registry(monkeypatch):
    from arlo_dag.blocks import registry
    from arlo_dag.core.errors import ArloTypeError
    from arlo_dag.core.session import MemoDict
    from arlo_dag.tuners import automatic_model_generation_default

    monkeypatch.setattr(registry, "_DEFAULT_TUNERS", MemoDict())
    messages = []

    class _Log:
        def info(self, msg):
            messages.append(msg)

    assert automatic_model_generation_default(online=True, logger=_Log()) == {}
    assert "no default tuners are registered for 'online'" in messages[0]
    registry.register_default_tuners("online", lambda seeder, n_agents, n_generations, logger: {"x": 1})
    with pytest.raises(ArloTypeError, match="dict"):
        automatic_model_generation_default(online=True)
    with pytest.raises(ArloValueError, match="kind"):
        registry.register_default_tuners("sideways", lambda **kw: {})
    with pytest.raises(ArloTypeError, match="callable"):
        registry.register_default_tuners("online", None)
    assert registry.default_tuner_kind(online=False, has_env=True) == "offline_env"


def test_placeholder_metric_declares_it_cannot_evaluate():
    from arlo_dag import Metric, SomeSpecificMetric

    assert Metric.can_evaluate and not SomeSpecificMetric.can_evaluate
    assert DiscountedReward(obj_name="dr", n_episodes=1).can_evaluate
