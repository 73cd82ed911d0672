"""``python -m arlo_dag run``: load a pipeline file, apply the command line's overrides, run it.

One run directory per run (``--run-dir``, default ``runs/<timestamp>/``) holds ``results.json``,
each pipeline's output and, for a tuning, the tuner's own directory ``<run dir>/<tuner obj_name>/``
(its trial table, study, agents and summary).  Running again with the same ``--run-dir`` resumes
a tuning; a new run directory starts a new study, whose finished trials are still cache hits.
"""

from __future__ import annotations

import datetime
import json
import os
import time
from typing import TYPE_CHECKING, Any

from arlo_dag.app.cluster_option import load_cluster
from arlo_dag.app.overrides import apply_overrides
from arlo_dag.app.pipeline_file import load_default_pipeline, load_pipeline_file
from arlo_dag.core.errors import ArloValueError
from arlo_dag.engine.cache import Store
from arlo_dag.engine.cache_admin import parse_size
from arlo_dag.engine.dag import force_stages
from arlo_dag.engine.executor import check_scheduler_address, check_workers, make_executor
from arlo_dag.engine.store_cap import MAX_SIZE_ENV, enforce
from arlo_dag.engine.store_signing import TRUST_UNSIGNED_ENV
from arlo_dag.engine.store_trust import REFUSED_NOTE, refused
from arlo_dag.engine.writer import not_stored as writer_not_stored
from arlo_dag.tuners.learning_curve import learning_curve_html, learning_curve_points

if TYPE_CHECKING:
    import argparse
    from collections.abc import Sequence

__all__ = ["run_command", "format_records", "new_run_dir"]


def new_run_dir(root: str = "runs") -> str:
    """``<root>/<YYYYmmdd-HHMMSS-ffffff>``: a fresh run directory name (not created)."""
    return os.path.join(root, datetime.datetime.now().strftime("%Y%m%d-%H%M%S-%f"))


def _apply_seed(block, seed) -> None:
    block.set_local_prng(seed)
    block.eval_metric.set_local_prng(seed)
    for inner in getattr(block, "list_of_block_objects", []):
        _apply_seed(inner, seed)


def format_records(records: Sequence[Any]) -> str:
    """A text table of stage records."""
    rows = [(r.label, r.status, f"{r.seconds:.3f}", (r.key or "-")[:12]) for r in records]
    head = ("stage", "cache", "seconds", "key")
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, "-" * len(line)]
    out += ["  ".join(str(c).ljust(w) for c, w in zip(row, widths)) for row in rows]
    out += [f"not cached: {r.label}: {r.reason}" for r in records if r.status == "uncached" and r.reason]
    out += [f"{r.reason}: {r.label}" for r in records if r.status == "miss" and r.reason]  # e.g. continued
    return "\n".join(out)


def _explain(pf, store, args) -> int:
    """``run --explain``: compile each pipeline of the file and say what a run would do."""
    from arlo_dag.engine.explain import explain_plan, format_explanation

    if pf.tuner is not None:
        print(f"tuner '{pf.tuner.obj_name}': --explain shows the pipelines of a file; a tuning's trials are planned "
              "as they are asked.")
    for name, pipeline in pf.pipelines.items():
        if args.seed is not None:
            _apply_seed(pipeline, args.seed)
        plan = pipeline.plan(train_data=pf.train_data, env=pf.env)
        if args.recompute:
            plan = force_stages(plan, args.recompute)
        print(format_explanation(explain_plan(plan, store, pipeline.obj_name), title=name))
    return 0


def _tune(pf, args, store, executor, run_dir, results) -> None:
    tuner = pf.tuner
    if args.seed is not None:
        tuner.set_local_prng(args.seed)
    tuner.tune(train_data=pf.train_data, env=pf.env, store=store, executor=executor, run_dir=run_dir)
    summary: Any = getattr(tuner, "summary", lambda: {})()
    results["tuning"] = summary
    results["tuner_dir"] = getattr(tuner, "run_dir", None)
    print(json.dumps(summary, indent=2, default=str))


def _learn(name, pipeline, pf, args, store, executor, run_dir, results) -> None:
    import cloudpickle

    if args.seed is not None:
        _apply_seed(pipeline, args.seed)
    pipeline.update_verbosity(args.verbosity)
    t0 = time.perf_counter()
    output = pipeline.learn(train_data=pf.train_data, env=pf.env, store=store, executor=executor,
                            progress=not args.no_progress, recompute=args.recompute)
    seconds = time.perf_counter() - t0
    records = pipeline.last_run.records
    hits = sum(r.status == "hit" for r in records)
    print(f"\n== {name}: {hits}/{len(records)} stages from the cache, {seconds:.2f} s")
    print(format_records(records))
    if output.policy_eval is not None:
        ev = output.policy_eval
        print(f"evaluation ({type(pipeline.eval_metric).__name__}): mean {ev['eval_mean']:.6g}, "
              f"var {ev['eval_var']:.6g} over {len(ev.get('per_episode', []))} episodes")
    with open(os.path.join(run_dir, f"{name}_output.pkl"), "wb") as fh:
        cloudpickle.dump(output, fh)
    entry = {"name": name, "seconds": seconds, "stages": [r.as_dict() for r in records],
             "evaluation": output.policy_eval}
    evals = (getattr(output, "extras", None) or {}).get("dict_of_evals")
    if evals:  # an online run's learning curve: a page beside results.json, and its points in it
        page = learning_curve_html(evals, os.path.join(run_dir, f"{name}_learning_curve.html"),
                                   title=f"{name}: learning curve")
        entry["learning_curve"] = {"html": page, "points": learning_curve_points(evals)}
        print(f"learning curve: {page}")
    results["runs"].append(entry)


def _enforce_cap(store, results, refused_before: int = 0) -> None:
    """The size cap, once the run is over (see :func:`arlo_dag.engine.store_cap.enforce`), and the store's
    summary: entries evicted, not stored, and refused (untrusted: ``refused_before`` were before the run)."""
    from arlo_dag.app.cache_command import human_size

    evicted = enforce(store, final=True)
    not_stored = [{"key": key, "stage": stage, "reason": reason} for key, stage, reason in writer_not_stored()]
    # this process's refusals, or the stages whose record says so (those that ran on Dask workers too)
    stages = [st for run in results["runs"] for st in run["stages"] if REFUSED_NOTE in (st.get("reason") or "")]
    n_refused = max(refused(store) - refused_before, len(stages))
    results["store"] = {"max_size": store.max_size, "evicted": len(evicted), "not_stored": not_stored,
                        "refused": n_refused, "trust_unsigned": store.trust_unsigned}
    if n_refused:
        print(f"\nrefused {n_refused} untrusted store entr{'y' if n_refused == 1 else 'ies'} (unsigned or signed with "
              "another key: not read, recomputed; the warnings name them)")
    if evicted:
        print(f"\nsize cap {human_size(store.max_size)}: evicted {len(evicted)} least recently used entries "
              f"({human_size(sum(e.size for e in evicted))}) from {store.root}")
    if not_stored:
        print(f"\nnot stored ({len(not_stored)}, the store could not take them; computed again next time): "
              + "; ".join(f"{n['stage']} ({n['key'][:12]})" for n in not_stored))


def run_command(args: argparse.Namespace) -> int:
    """Run ``args.pipeline_file`` (the default pipeline when None) as the parsed ``run`` arguments say.

    With ``--scheduler`` or ``--cluster`` the executor is connected first, before the pipeline file is
    imported: an unreachable scheduler, or a cluster factory that fails, is refused before the file's
    import-time work runs.

    Raises:
        PipelineFileError, ArloValueError, SchedulerUnreachableError: before any stage runs.
    """
    started = time.time()
    check_workers(args.workers)  # before the pipeline file is imported (it may learn at import)
    cluster_spec = getattr(args, "cluster", None)
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)
        if cluster_spec is not None:
            raise ArloValueError("--scheduler and --cluster: give one of them.")
    os.environ["ARLO_DAG_CACHE"] = args.cache_dir  # a pipeline file's own learn() calls use the same store
    cap = getattr(args, "cache_max_size", None)
    if cap is not None:
        parse_size(cap, "--cache-max-size")  # a bad size fails before the file is imported
        os.environ[MAX_SIZE_ENV] = str(cap)  # ... and the same cap (local Dask workers inherit it too)
    if getattr(args, "trust_unsigned_store", False):
        os.environ[TRUST_UNSIGNED_ENV] = "1"  # ... and the same trust
    executor = None
    if args.scheduler is not None or cluster_spec is not None:
        # connected now: an unreachable scheduler is refused before the file's import-time work runs
        cluster = load_cluster(cluster_spec) if cluster_spec is not None else None
        executor = make_executor(scheduler=args.scheduler, cluster=cluster, progress=not args.no_progress)
    try:
        return _run(args, started, cap, executor)
    finally:
        if executor is not None:
            executor.close()


def _run(args, started, cap, executor):
    """The rest of :func:`run_command`, with the cluster's executor connected already (None: made here)."""
    pf = load_default_pipeline() if args.pipeline_file is None else load_pipeline_file(args.pipeline_file)
    for note in apply_overrides(pf, args):
        print(f"override: {note}")
    store = Store(args.cache_dir, max_size=cap)
    if args.explain:
        return _explain(pf, store, args)
    run_dir = args.run_dir or new_run_dir()
    os.makedirs(run_dir, exist_ok=True)
    own = executor is None
    if own:
        executor = make_executor(workers=args.workers, progress=not args.no_progress)
    results = {"pipeline_file": pf.path, "cache_dir": store.root, "seed": args.seed, "workers": args.workers,
               "scheduler": args.scheduler, "cluster": getattr(args, "cluster", None), "run_dir": run_dir,
               "started": datetime.datetime.fromtimestamp(started).isoformat(), "runs": []}
    refused_before = refused(store)
    try:
        if pf.tuner is not None:
            _tune(pf, args, store, executor, run_dir, results)
        for name, pipeline in pf.pipelines.items():
            _learn(name, pipeline, pf, args, store, executor, run_dir, results)
    finally:
        if own:
            executor.close()
    _enforce_cap(store, results, refused_before)
    results["seconds"] = time.time() - started
    with open(os.path.join(run_dir, "results.json"), "w") as fh:
        json.dump(results, fh, indent=2, default=str)
    print(f"\nresults: {os.path.join(run_dir, 'results.json')}")
    return 0
