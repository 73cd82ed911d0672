"""``python -m arlo_dag``: run pipeline files, manage the cache, export datasets.

    python -m arlo_dag run [PIPELINE_FILE] [--cache-dir DIR] [--cache-max-size SIZE] [--workers N]
                           [--scheduler ADDRESS | --cluster MODULE:FACTORY]
                           [--seed S] [--verbosity V] [--run-dir DIR] [--no-progress]
                           [--explain] [--recompute STAGE ...]
                           [--n-trials N] [--sampler {TPE,CMA-ES,RANDOM,GRID}] [--n-seeds K]
                           [--eval-episodes E] [--study-name NAME] [--storage URL]
                           [--pruner {none,median,halving,hyperband}] [--genetic-mode {generational,steady_state}]
                           [--strategy {sampler,hyperband}] [--set NAME=VALUE ...] [--params FILE.yaml]
    python -m arlo_dag cache {ls,size,show KEY,gc,pin,unpin,rm,clear,init --shared PATH} [--cache-dir DIR]
                             [--older-than 7d] [--max-size SIZE] [--dry-run] [KEY|PIPELINE ...] [--yes]
    python -m arlo_dag export STAGE_OR_KEY OUT.parquet|OUT.h5 [--cache-dir DIR] [--pipeline NAME]
    python -m arlo_dag --version

This module imports only :mod:`argparse`: each subcommand imports what it needs when it runs, so
``--help``, ``--version`` and ``cache`` never load torch, MushroomRL, Dask or Optuna.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import TYPE_CHECKING

from arlo_dag.core.version import __version__

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = ["main", "build_parser"]

_DEFAULT_CACHE_DIR = ".arlo_cache"  # arlo_dag.engine.cache.DEFAULT_CACHE_DIR (not imported: start-up time)
_SAMPLERS = ("TPE", "CMA-ES", "RANDOM", "GRID")  # arlo_dag.tuners.optuna_tuner.SAMPLERS
_PRUNERS = ("none", "median", "halving", "hyperband")  # arlo_dag.app.overrides.PRUNERS
_GENETIC_MODES = ("generational", "steady_state")  # arlo_dag.tuners.genetic.MODES
_STRATEGIES = ("sampler", "hyperband")  # arlo_dag.tuners.optuna_tuner.STRATEGIES


def _cache_dir_option(parser) -> None:
    parser.add_argument("--cache-dir", default=os.environ.get("ARLO_DAG_CACHE", _DEFAULT_CACHE_DIR),
                        help="cache directory or fsspec URL (default: $ARLO_DAG_CACHE or .arlo_cache)")
    parser.add_argument("--trust-unsigned-store", action="store_true",
                        help="read entries that are unsigned or signed with another key (anyone who can write the "
                             "store can then run code in this run)")


def _run_parser(sub) -> None:
    run = sub.add_parser("run", help="run a pipeline file (default: the built-in offline pipeline)")
    run.add_argument("pipeline_file", nargs="?", default=None, help="a Python file defining 'pipeline' or 'tuner'")
    _cache_dir_option(run)
    run.add_argument("--cache-max-size", default=None, metavar="SIZE",
                     help="the store's size cap for this run: 500M, 5G, 5GiB, 0 for none (default: "
                          "$ARLO_DAG_CACHE_MAX_SIZE, else max_size in <cache>/config.toml, else 5GiB); least recently "
                          "used entries are evicted past it, budget points first")
    run.add_argument("--workers", type=int, default=1, help="Dask LocalCluster workers (1: run serially)")
    run.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    run.add_argument("--cluster", default=None, metavar="MODULE:FACTORY",
                     help="run on the distributed cluster object FACTORY() returns (a SLURMCluster, a Kubernetes "
                          "cluster, a Client...); MODULE is importable from here or a .py file (docs/clusters.md)")
    run.add_argument("--seed", type=int, default=None, help="seed every block and the metric with this value")
    run.add_argument("--verbosity", type=int, default=1, choices=range(5), help="0-4 (default 1), tuners too")
    run.add_argument("--run-dir", default=None,
                     help="the run directory: results.json, outputs and the tuner's files (default "
                          "runs/<timestamp>; give an earlier run's directory to resume its tuning)")
    run.add_argument("--no-progress", action="store_true", help="hide progress bars (tuners too)")
    run.add_argument("--explain", action="store_true",
                     help="print the plan without running it: per stage, hit or miss and what changed since the last "
                          "run of that pipeline")
    run.add_argument("--recompute", action="append", default=[], metavar="STAGE",
                     help="run this stage (a block's obj_name) and all downstream of it again, although stored "
                          "(repeatable)")
    tune = run.add_argument_group("overrides of the file's tuner and metric")
    tune.add_argument("--n-trials", type=int, default=None, help="the tuner's n_trials")
    tune.add_argument("--sampler", choices=_SAMPLERS, default=None, help="the Optuna tuner's sampler")
    tune.add_argument("--n-seeds", type=int, default=None, help="seeds per trial (the tuner's n_seeds)")
    tune.add_argument("--eval-episodes", type=int, default=None, help="the evaluation metric's n_episodes")
    tune.add_argument("--study-name", default=None, help="the name of a new Optuna study")
    tune.add_argument("--storage", default=None, help="the Optuna tuner's storage: journal, sqlite or a URL")
    tune.add_argument("--pruner", choices=_PRUNERS, default=None, help="the Optuna tuner's pruner")
    tune.add_argument("--strategy", choices=_STRATEGIES, default=None,
                      help="the Optuna tuner's strategy: sampler (n_trials draws) or hyperband (brackets over the "
                           "tuned budget, promotions continued from budget points)")
    tune.add_argument("--genetic-mode", choices=_GENETIC_MODES, default=None,
                      help="the genetic tuner's mode: generational (ARLO's) or steady_state (a new agent as soon as a "
                           "worker frees)")
    hps = run.add_argument_group("hyper-parameters (flat names '<block obj_name>.<hp_name>')")
    hps.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="set a hyper-parameter's value (fqi.n_estimators=30), a numerical one's range "
                          "(fqi.n_estimators=10:200) or a categorical one's values (x=[a,b]); ranges and values "
                          "are tuned (repeatable)")
    hps.add_argument("--params", default=None, metavar="FILE.yaml",
                     help="the same from a YAML mapping of names to values (rl-zoo style); --set wins")


def _cache_parser(sub) -> None:
    cache = sub.add_parser("cache", help="inspect or prune the cache")
    actions = cache.add_subparsers(dest="action", required=True)
    for name, what in (("ls", "list each entry: key, kind, stage, pipeline, size, last use; the bytes per kind"),
                       ("size", "the total size, the bytes per kind (datasets, models, points...) and the size cap")):
        _cache_dir_option(actions.add_parser(name, help=what))
    show = actions.add_parser("show", help="one entry's manifest: files, formats, metadata, observed inputs")
    show.add_argument("key", metavar="KEY", help="a cache key or a unique prefix, as 'ls' shows them")
    _cache_dir_option(show)
    gc = actions.add_parser("gc", help="remove entries unused for a while, or evict down to a size")
    gc.add_argument("--older-than", default=None, metavar="AGE", help="e.g. 90s, 30m, 12h, 7d, 2w")
    gc.add_argument("--max-size", default=None, metavar="SIZE",
                    help="evict as the size cap does (budget points first, least recently used first) down to "
                         "SIZE: 500M, 5G, 5GiB")
    gc.add_argument("--dry-run", action="store_true", help="only say what would be removed")
    _cache_dir_option(gc)
    for name, what in (("pin", "keep a pipeline's entries (or one entry, by key) from eviction; alone: list pins"),
                       ("unpin", "undo 'pin'")):
        pin = actions.add_parser(name, help=what)
        pin.add_argument("names", nargs="*" if name == "pin" else "+", metavar="PIPELINE|KEY")
        _cache_dir_option(pin)
    rm = actions.add_parser("rm", help="remove entries by key (or a unique prefix, as 'ls' shows them)")
    rm.add_argument("keys", nargs="+", metavar="KEY")
    _cache_dir_option(rm)
    clear = actions.add_parser("clear", help="remove every entry (asks first)")
    clear.add_argument("--yes", "-y", action="store_true", help="do not ask")
    _cache_dir_option(clear)
    init = actions.add_parser("init", help="write a key file a team shares, and print how to use it")
    init.add_argument("--shared", required=True, metavar="PATH", help="the key file, or a folder to put it in")
    _cache_dir_option(init)


def _export_parser(sub) -> None:
    export = sub.add_parser("export", help="write a cached dataset to Parquet or HDF5 (D4RL/Minari keys)")
    export.add_argument("target", metavar="STAGE_OR_KEY",
                        help="a cache key (or unique prefix), or a stage (block obj_name) of a recorded run")
    export.add_argument("out", metavar="OUT", help="the file to write: .parquet, or .h5/.hdf5")
    export.add_argument("--pipeline", default=None, help="the pipeline whose last run names the stage (default: "
                                                         "the most recent plan record holding that stage)")
    _cache_dir_option(export)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m arlo_dag`` (imports nothing beyond argparse)."""

    parser = argparse.ArgumentParser(prog="python -m arlo_dag", description="arlo_dag: cached AutoRL pipelines.")
    parser.add_argument("--version", action="version", version=f"arlo_dag {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _run_parser(sub)
    _cache_parser(sub)
    _export_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) and run the subcommand; return its exit status
    (2 with the message on stderr for an arlo_dag error)."""
    args = build_parser().parse_args(argv)
    from arlo_dag.core.errors import ArloError

    try:
        if args.command == "cache":
            from arlo_dag.app.cache_command import cache_command

            return cache_command(args)
        if args.command == "export":
            from arlo_dag.app.export_command import export_command

            return export_command(args)
        from arlo_dag.app.run_command import run_command

        return run_command(args)
    except ArloError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
