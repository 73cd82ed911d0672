"""``python -m arlo_dag``: run pipeline files and manage the cache.

    python -m arlo_dag run [PIPELINE_FILE] [--cache-dir DIR] [--workers N] [--scheduler ADDRESS]
                           [--seed S] [--verbosity V] [--run-dir DIR] [--no-progress]
                           [--explain] [--recompute STAGE ...]
    python -m arlo_dag cache {ls,size,clear} [--cache-dir DIR]
"""

import argparse
import datetime
import json
import os
import sys
import time

import cloudpickle

from arlo_dag.app.pipeline_file import load_default_pipeline, load_pipeline_file
from arlo_dag.core.errors import ArloError
from arlo_dag.engine.cache import DEFAULT_CACHE_DIR, Store
from arlo_dag.engine.dag import force_stages
from arlo_dag.engine.executor import check_scheduler_address, check_workers, make_executor
from arlo_dag.engine.explain import explain_plan, format_explanation

__all__ = ["main", "build_parser"]


def build_parser():
    parser = argparse.ArgumentParser(prog="python -m arlo_dag", description="arlo_dag: cached AutoRL pipelines.")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a pipeline file (default: the built-in offline pipeline)")
    run.add_argument("pipeline_file", nargs="?", default=None, help="a Python file defining 'pipeline'")
    run.add_argument("--cache-dir", default=os.environ.get("ARLO_DAG_CACHE", DEFAULT_CACHE_DIR),
                     help="cache directory or fsspec URL (default: $ARLO_DAG_CACHE or .arlo_cache)")
    run.add_argument("--workers", type=int, default=1, help="Dask LocalCluster workers (1: run serially)")
    run.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    run.add_argument("--seed", type=int, default=None, help="seed every block and the metric with this value")
    run.add_argument("--verbosity", type=int, default=1, choices=range(5), help="0-4 (default 1)")
    run.add_argument("--run-dir", default=None, help="where results.json goes (default runs/<timestamp>)")
    run.add_argument("--no-progress", action="store_true", help="hide progress bars")
    run.add_argument("--explain", action="store_true",
                     help="print the plan without running it: per stage, hit or miss and what changed since the last "
                          "run of that pipeline")
    run.add_argument("--recompute", action="append", default=[], metavar="STAGE",
                     help="run this stage (a block's obj_name) and all downstream of it again, although stored "
                          "(repeatable)")
    cache = sub.add_parser("cache", help="inspect or clear the cache")
    cache.add_argument("action", choices=["ls", "size", "clear"])
    cache.add_argument("--cache-dir", default=os.environ.get("ARLO_DAG_CACHE", DEFAULT_CACHE_DIR))
    return parser


def _human(n):
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _cache_command(args):
    store = Store(args.cache_dir)
    if args.action == "ls":
        entries = store.entries()
        for e in entries:
            when = datetime.datetime.fromtimestamp(e.created).strftime("%Y-%m-%d %H:%M:%S")
            print(f"{e.key[:16]}  {when}  {_human(e.size):>10}  {e.stage}")
        print(f"{len(entries)} entries, {_human(sum(e.size for e in entries))} in {store.root}")
    elif args.action == "size":
        entries = store.entries()
        print(f"{_human(sum(e.size for e in entries))} in {len(entries)} entries ({store.root})")
    else:
        n = len(store.entries())
        store.clear()
        print(f"cleared {n} entries from {store.root}")
    return 0


def _apply_seed(block, seed):
    block.set_local_prng(seed)
    block.eval_metric.set_local_prng(seed)
    for inner in getattr(block, "list_of_block_objects", []):
        _apply_seed(inner, seed)


def _apply_verbosity(block, verbosity):
    block.update_verbosity(verbosity)


def format_records(records):
    """A text table of stage records."""
    rows = [(r.label, r.status, f"{r.seconds:.3f}", (r.key or "-")[:12]) for r in records]
    head = ("stage", "cache", "seconds", "key")
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, "-" * len(line)]
    out += ["  ".join(str(c).ljust(w) for c, w in zip(row, widths)) for row in rows]
    out += [f"not cached: {r.label}: {r.reason}" for r in records if r.status == "uncached" and r.reason]
    return "\n".join(out)


def _explain_command(pf, store, args):
    """``run --explain``: compile each pipeline of the file and say what a run would do."""

    if pf.tuner is not None:
        print(f"tuner '{pf.tuner.obj_name}': --explain shows the pipelines of a file; a tuning's trials are planned "
              "as they are asked.")
    for name, pipeline in pf.pipelines.items():
        if args.seed is not None:
            _apply_seed(pipeline, args.seed)
        plan = pipeline.plan(train_data=pf.train_data, env=pf.env)
        if args.recompute:
            force_stages(plan, args.recompute)
        print(format_explanation(explain_plan(plan, store, pipeline.obj_name), title=name))
    return 0


def _run_command(args):
    started = time.time()
    check_workers(args.workers)  # before the pipeline file is imported (it may learn at import)
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)
    os.environ["ARLO_DAG_CACHE"] = args.cache_dir  # a pipeline file's own learn() calls use the same store
    pf = load_default_pipeline() if args.pipeline_file is None else load_pipeline_file(args.pipeline_file)
    if args.explain:
        return _explain_command(pf, Store(args.cache_dir), args)
    run_dir = args.run_dir or os.path.join("runs", datetime.datetime.now().strftime("%Y%m%d-%H%M%S-%f"))
    os.makedirs(run_dir, exist_ok=True)
    store = Store(args.cache_dir)
    executor = make_executor(workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress)
    results = {"pipeline_file": pf.path, "cache_dir": store.root, "seed": args.seed, "workers": args.workers,
               "scheduler": args.scheduler, "started": datetime.datetime.fromtimestamp(started).isoformat(),
               "runs": []}
    try:
        if pf.tuner is not None:
            if args.seed is not None:
                pf.tuner.set_local_prng(args.seed)
            # run_dir None: the tuner's own stable directory, so the same command resumes the study
            best = pf.tuner.tune(train_data=pf.train_data, env=pf.env, store=store, executor=executor,
                                 run_dir=args.run_dir)
            summary = getattr(pf.tuner, "summary", lambda: {})()
            results["tuning"] = summary
            print(json.dumps(summary, indent=2, default=str))
            del best
        for name, pipeline in pf.pipelines.items():
            if args.seed is not None:
                _apply_seed(pipeline, args.seed)
            _apply_verbosity(pipeline, args.verbosity)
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
            results["runs"].append({"name": name, "seconds": seconds, "stages": [r.as_dict() for r in records],
                                    "evaluation": output.policy_eval})
    finally:
        executor.close()
    results["seconds"] = time.time() - started
    with open(os.path.join(run_dir, "results.json"), "w") as fh:
        json.dump(results, fh, indent=2, default=str)
    print(f"\nresults: {os.path.join(run_dir, 'results.json')}")
    return 0


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return _cache_command(args) if args.command == "cache" else _run_command(args)
    except ArloError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
