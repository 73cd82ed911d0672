"""Runtime services travel in a StageContext beside a stage's params, never in them: the default
pipeline's params hold none, node keys do not depend on the store or the executor, a stage that declares
``context`` gets one (and resumes through it bitwise), compiled plans are immutable."""

import dataclasses
import importlib.util
import logging
import pathlib
import uuid

import numpy as np
import pytest

from arlo_dag import BlockOutput, Store, stage
from arlo_dag.core.logger import Logger
from arlo_dag.core.session import current_session
from arlo_dag.engine.dag import force_stages
from arlo_dag.engine.executor import DaskExecutor, Executor, SerialExecutor
from arlo_dag.engine.point_index import ResumePoint
from arlo_dag.engine.point_sink import PointSink
from arlo_dag.engine.stage_context import StageContext, accepts_context
from arlo_dag.engine.writer import PendingWrites
from tests.conftest import make_small_offline_pipeline
from tests.helpers.offline_blocks import after_random_data, n_iterations, offline_block

ROOT = next(p for p in pathlib.Path(__file__).resolve().parents if (p / "pipelines").is_dir())
SERVICES = (Store, SerialExecutor, DaskExecutor, PointSink, Logger, logging.Logger, ResumePoint, StageContext,
            PendingWrites)


def _services_in(value, depth=0):
    """The runtime services in ``value`` or in the dicts, lists, tuples and sets it holds."""
    if isinstance(value, SERVICES) or isinstance(value, Executor):
        return [value]
    if depth > 6:
        return []
    if isinstance(value, dict):
        return [s for v in value.values() for s in _services_in(v, depth + 1)]
    if isinstance(value, (list, tuple, set, frozenset)):
        return [s for v in value for s in _services_in(v, depth + 1)]
    return []


def _default_pipeline():
    spec = importlib.util.spec_from_file_location("arlo_default_pipeline", ROOT / "pipelines" / "default.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.pipeline, module.env


@pytest.mark.slow
def test_no_node_param_of_the_default_pipeline_is_a_runtime_service():
    pipeline, env = _default_pipeline()
    plan = pipeline.plan(env=env)
    assert plan.nodes and all(n.key is not None for n in plan.nodes)
    for node in plan.nodes:
        found = _services_in(node.params)
        assert not found, f"{node.name}: params hold {[type(s).__name__ for s in found]}"
        assert not {"block_checkpoint", "block_resume_from"} & set(node.params)


def _keys(records):
    return [r.static_key for r in records]


@pytest.mark.slow
def test_node_keys_do_not_depend_on_the_store_or_the_executor(tmp_path, car_on_hill):
    from distributed import LocalCluster

    planned = make_small_offline_pipeline().plan(env=car_on_hill).keys
    assert all(k is not None for k in planned)
    # a first run in the process imports the point formats' library inside the FQI stage, which its entry
    # then records as a run-time input (a variant key): warm up first, so that entry keys compare too
    make_small_offline_pipeline().learn(env=car_on_hill, store=Store(str(tmp_path / "warm")), progress=False)
    runs = {}
    for name, store in (("store a", Store(str(tmp_path / "a"))), ("store b", Store(str(tmp_path / "b"))),
                        ("fsspec store", Store(f"memory://stage-context-{uuid.uuid4().hex}")), ("no store", False)):
        pipe = make_small_offline_pipeline()
        pipe.learn(env=car_on_hill, store=store, executor=SerialExecutor(progress=False), progress=False)
        runs[name] = pipe.last_run.records
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
            DaskExecutor(cluster=cluster) as ex:
        pipe = make_small_offline_pipeline()
        pipe.learn(env=car_on_hill, store=Store(str(tmp_path / "d")), executor=ex, progress=False)
        runs["dask"] = pipe.last_run.records
    for name, records in runs.items():
        assert _keys(records) == planned, name
    assert ([r.key for r in runs["store a"]] == [r.key for r in runs["store b"]] == [r.key for r in runs["fsspec store"]]
            == [r.key for r in runs["dask"]])
    assert [r.status for r in runs["no store"]] == ["uncached"] * len(planned)


SEEN = current_session().memo("tests.stage_context.seen", kind="state", calls=[])  # not hashed: a MemoDict


@stage(version="1")
def _accumulate(params, data, env, seed, context=None):
    """Adds one seeded draw per iteration, offering the running total at each: continues from a point."""
    SEEN["calls"].append((context, params))
    start = context.resume_point()
    k0, total = (start.value, start.state["total"]) if start is not None else (0, 0.0)
    for k in range(k0 + 1, params["n_iterations"] + 1):
        total += float(np.random.default_rng([seed, k]).normal())
        context.offer_point(k, {"total": total})
    return BlockOutput(obj_name=params["block_obj_name"], env=env,
                       train_data=data.copy_with(rewards=data.get_rewards() * 0 + total))


_Accumulate = offline_block(_accumulate, budget=True)


def _budget_run(n, store, env):
    # an old four-argument stage (the random data generation) beside the one with a context
    pipeline = after_random_data(lambda metric: _Accumulate(eval_metric=metric, obj_name="acc", verbosity=0,
                                                            algo_params={"n_iterations": n_iterations(n)}), "budget")
    executor = SerialExecutor(progress=False)
    out = pipeline.learn(env=env, store=store, executor=executor, progress=False)
    return out.train_data.get_rewards()[0], pipeline.last_run.records[1], executor


def test_a_stage_declaring_context_gets_one_and_continues_through_it_bitwise(tmp_path, monkeypatch, car_on_hill):
    monkeypatch.setenv("ARLO_DAG_POINT_EVERY", "1")  # store every point, however cheap to refit
    store = Store(str(tmp_path / "c"))
    SEEN["calls"].clear()
    _, record, executor = _budget_run(3, store, car_on_hill)
    assert record.status == "miss" and "continued" not in record.reason
    (context, params), = SEEN["calls"]
    assert isinstance(context, StageContext) and context.store is store and context.executor is executor
    assert context.resume_from is None and isinstance(context.checkpoint, PointSink)
    assert not _services_in(params)
    SEEN["calls"].clear()
    longer, record, _ = _budget_run(6, store, car_on_hill)
    assert record.reason == "continued from n_iterations=3", record
    (context, _), = SEEN["calls"]
    assert context.resume_point().value == 3
    scratch, record, _ = _budget_run(6, Store(str(tmp_path / "s")), car_on_hill)
    assert "continued" not in record.reason
    assert longer.tobytes() == scratch.tobytes()  # bitwise


def test_accepts_context_reads_the_signature():
    def old(params, data, env, seed):
        return None

    def new(params, data, env, seed, context=None):
        return None

    def keyword_only(params, data, env, seed, *, context):
        return None

    assert not accepts_context(old) and accepts_context(new) and accepts_context(keyword_only)
    assert accepts_context(new)  # memoised: the same answer again
    assert not accepts_context(len)


def test_a_compiled_plan_is_immutable_and_forcing_builds_a_new_one(car_on_hill):
    plan = make_small_offline_pipeline().plan(env=car_on_hill)
    assert isinstance(plan.nodes, tuple) and isinstance(plan.block_outputs, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.nodes[0].force = True
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.output = "x"
    forced = force_stages(plan, ["fqi"])
    assert not any(n.force for n in plan.nodes)
    assert [n.name for n in forced.nodes if n.force] == ["3:fqi", "4:evaluate"]
    assert forced.keys == plan.keys
