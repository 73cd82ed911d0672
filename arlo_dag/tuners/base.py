"""The :class:`Tuner` base (§25): checks, run directory, trial table, saves, progress, held-out seeds.

A subclass implements :meth:`Tuner._search`, asking for trials with :meth:`Tuner._launch` and
collecting them with :meth:`Tuner._collect`; everything else is shared:

- only ``is_parametrised`` blocks are tuned (others are learnt once and returned);
- every trial runs :func:`~arlo_dag.tuners.trials.run_trial` on the executor, once per seed of
  ``n_seeds`` (its evaluation is the mean over seeds, the spread is kept);
- the run directory is bound to a fingerprint of the tuning problem (see
  :mod:`arlo_dag.tuners.identity`): the same problem resumes it, a changed one moves it aside to
  ``<run_dir>.<old fingerprint[:8]>`` (untouched) and starts afresh, saying what changed;
- every trial's params, seeds, evaluation, duration and status go to ``trials.jsonl`` (appended as
  each trial ends, so a crash loses nothing) and ``trials.csv`` / ``trials.parquet`` in the run
  directory; a categorical value is recorded by its index into ``possible_values``
  (``param_index:<key>``) beside a readable form (``param:<key>``), and rebuilt by index;
- the agent is saved every ``output_save_periodicity`` trials and at every new best;
- at the end the best configuration is re-evaluated on ``n_holdout_seeds`` seeds never used in the
  tuning, reported beside its tuning score in ``summary.json``, and the heatmap is drawn.
"""

import copy
import datetime
import json
import math
import os
import time
from abc import ABC, abstractmethod

import cloudpickle
import numpy as np

from arlo_dag.blocks.kinds import FeatureEngineering, ModelGeneration
from arlo_dag.blocks.pipeline import RLPipeline
from arlo_dag.core.errors import ArloTypeError, ArloValueError, HyperParameterError
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.engine.executor import DaskExecutor, SerialExecutor
from arlo_dag.engine.metric import Metric
from arlo_dag.engine.run import resolve_store
from arlo_dag.tuners.heatmap import create_explanatory_heatmap
from arlo_dag.tuners.identity import (
    choice_index,
    explain_changes,
    problem_identity,
    read_problem,
    readable_choice,
    write_problem,
)
from arlo_dag.tuners.trials import TrialPool, TrialResult, run_trial, seed_agent
from arlo_dag.units.hyperparameter import Categorical
from arlo_dag.units.input_loaders import InputLoader

__all__ = ["Tuner", "DEFAULT_RUNS_DIR", "AGENTS_DIR"]

DEFAULT_RUNS_DIR = "arlo_runs"


def _derived_seeds(seeder, stream, n):
    """``n`` seeds (< 2**31) from the stream ``stream`` of ``seeder``: disjoint streams for tuning/held-out."""
    state = np.random.SeedSequence([int(seeder), int(stream)]).generate_state(max(n, 1), dtype=np.uint32)
    return [int(s) % (2**31 - 1) for s in state[:n]]


PARAM = "param:"
PARAM_INDEX = "param_index:"
AGENTS_DIR = "agents"


def _plain(value):
    """The readable form of a value in the trial table (numbers stay numbers; see ``readable_choice``)."""
    return readable_choice(value)


def _better(metric, value, best_row):
    """True when ``value`` is strictly better than the evaluation of ``best_row`` (or there is none)."""
    return metric.improves_on(value, None if best_row is None else best_row["eval_mean"])


def _now():
    return datetime.datetime.now().isoformat(timespec="seconds")


def _heatmap_flag(obj_name, create_heatmap, create_explanatory_heatmap):
    """``create_heatmap`` or its ARLO alias ``create_explanatory_heatmap`` (default True).

    Raises:
        ArloValueError: both given, with different values.
    """
    given = {name: value for name, value in (("create_heatmap", create_heatmap),
                                             ("create_explanatory_heatmap", create_explanatory_heatmap))
             if value is not None}
    for name, value in given.items():
        if not isinstance(value, (bool, np.bool_)):
            raise ArloTypeError(f"Tuner '{obj_name}': '{name}' must be a bool, got {value!r}.")
    if len(set(bool(v) for v in given.values())) > 1:
        raise ArloValueError(f"Tuner '{obj_name}': 'create_heatmap' ({create_heatmap!r}) and its ARLO alias "
                             f"'create_explanatory_heatmap' ({create_explanatory_heatmap!r}) disagree; give one.")
    return bool(next(iter(given.values()))) if given else True


class Tuner(AbstractUnit, ABC):
    """Base of the tuners (§25.1).

    Args:
        block_to_opt (Block): a FeatureEngineering or ModelGeneration block, or an RLPipeline.
        eval_metric (Metric): ranks the trials (its ``direction`` is the tuning direction).
        input_loader (InputLoader): makes each trial's ``train_data`` / ``env``.
        obj_name (str): the tuner's name; also the name of its run directory.
        output_save_periodicity (int, 25): save the agent every this many trials (and every new best).
        n_seeds (int, 1): beyond ARLO: seeds per trial; the trial's evaluation is their mean.
        n_holdout_seeds (int, 3): beyond ARLO: seeds, never used while tuning, on which the best
            configuration is re-evaluated at the end (0: skip).
        run_dir (str, None): the run directory; default ``<checkpoint_log_path or 'arlo_runs'>/<obj_name>``.
            It is stable (no time stamp) so that the same command finds and resumes it; it always holds
            the current problem (``problem.json``), an earlier problem's directory is moved aside to
            ``<run_dir>.<its fingerprint[:8]>`` (and moved back if that problem is tuned again).
        create_heatmap (bool, True): draw the hyper-parameter heatmap at the end (the reference's
            ``tune()`` always draws it).
        create_explanatory_heatmap (bool, None): ARLO's name for ``create_heatmap`` (ARLO's code
            defaults it to False); giving both with different values raises.
        progress (bool, True): a progress bar of trials with the best value so far.
        n_jobs (int, 1), job_type (str, 'process'): with no ``executor`` given to :meth:`tune`,
            ``n_jobs > 1`` runs the trials on that many parallel worker processes (a Dask
            ``LocalCluster`` started by ``tune()`` and closed when it returns).  ``job_type='thread'``
            runs them on worker processes too: stages seed process-wide generators (numpy's, torch's),
            so trials sharing a process would not be reproducible.
        (and the :class:`AbstractUnit` arguments)

    Raises:
        ArloTypeError / ArloValueError: a bad argument, naming it.
    """

    def __init__(self, block_to_opt, eval_metric, input_loader, obj_name, seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process", output_save_periodicity=25,
                 n_seeds=1, n_holdout_seeds=3, run_dir=None, create_heatmap=None, progress=True,
                 create_explanatory_heatmap=None):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)

        if not isinstance(block_to_opt, (FeatureEngineering, ModelGeneration, RLPipeline)):
            raise ArloTypeError(f"Tuner '{obj_name}': 'block_to_opt' must be a FeatureEngineering block, a "
                                f"ModelGeneration block or an RLPipeline, got {type(block_to_opt).__name__}.")
        if not isinstance(eval_metric, Metric):
            raise ArloTypeError(f"Tuner '{obj_name}': 'eval_metric' must be a Metric, got {type(eval_metric).__name__}.")
        if not isinstance(input_loader, InputLoader):
            raise ArloTypeError(f"Tuner '{obj_name}': 'input_loader' must be an InputLoader, got "
                                f"{type(input_loader).__name__}.")
        for name, value, low in (("output_save_periodicity", output_save_periodicity, 1), ("n_seeds", n_seeds, 1),
                                 ("n_holdout_seeds", n_holdout_seeds, 0)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ArloValueError(f"Tuner '{obj_name}': '{name}' must be an int >= {low}, got {value!r}.")
        self.block_to_opt = block_to_opt
        self.eval_metric = eval_metric
        self.input_loader = input_loader
        self.output_save_periodicity = int(output_save_periodicity)
        self.n_seeds = int(n_seeds)
        self.n_holdout_seeds = int(n_holdout_seeds)
        self.run_dir = run_dir or os.path.join(checkpoint_log_path or DEFAULT_RUNS_DIR, obj_name)
        self.create_heatmap = _heatmap_flag(obj_name, create_heatmap, create_explanatory_heatmap)
        self.progress = bool(progress)
        self.is_tune_successful = False
        self.trial_rows = []
        self.best_trial = None
        self.best_agent = None
        self.best_agent_eval = None
        self.holdout = None
        self.heatmap_path = None
        self.n_trials_run = 0

    # -- checks (§25) ----------------------------------------------------------------------------------------
    def is_metric_consistent_with_input_loader(self):
        """True when the input loader returns what the metric needs (dataset and/or env)."""
        if self.eval_metric.requires_dataset and not self.input_loader.returns_dataset:
            return False
        if self.eval_metric.requires_env and not self.input_loader.returns_env:
            return False
        return True

    def tuned_hyperparameters(self):
        """``{key: HyperParameter}`` of the ``to_mutate`` hyper-parameters of ``block_to_opt``."""
        return {k: hp for k, hp in (self.block_to_opt.get_params() or {}).items() if hp.to_mutate}

    def _check_before_tuning(self):
        if not self.is_metric_consistent_with_input_loader():
            need = [w for w, f in (("a dataset", self.eval_metric.requires_dataset),
                                   ("an environment", self.eval_metric.requires_env)) if f]
            give = [w for w, f in (("datasets", self.input_loader.returns_dataset),
                                   ("environments", self.input_loader.returns_env)) if f] or ["nothing"]
            raise ArloValueError(f"Tuner '{self.obj_name}': metric '{self.eval_metric.obj_name}' "
                                 f"({type(self.eval_metric).__name__}) needs {' and '.join(need)}, but input loader "
                                 f"'{self.input_loader.obj_name}' ({type(self.input_loader).__name__}) returns "
                                 f"{' and '.join(give)}.")
        if self.block_to_opt.is_parametrised and not self.tuned_hyperparameters():
            raise HyperParameterError(f"Tuner '{self.obj_name}': block '{self.block_to_opt.obj_name}' has no "
                                      "hyper-parameter with 'to_mutate' True: there is nothing to tune.")
        self._check_specific()

    def _check_specific(self):
        """Tuner-specific checks before any trial (override)."""

    def update_verbosity(self, new_verbosity):
        super().update_verbosity(new_verbosity)
        self.block_to_opt.update_verbosity(new_verbosity)
        self.input_loader.update_verbosity(new_verbosity)

    # -- entry point -----------------------------------------------------------------------------------------
    def tune(self, train_data=None, env=None, *, executor=None, store=None, resume=True, run_dir=None):
        """Tune ``block_to_opt`` on inputs made by the input loader from ``train_data`` / ``env``.

        Args:
            train_data (TabularDataSet, None), env (BaseEnvironment or EnvSpec, None): the original inputs.
            executor (SerialExecutor or DaskExecutor, None): where trials run; default serial, or, when
                the tuner's ``n_jobs`` > 1, a Dask ``LocalCluster`` of ``n_jobs`` worker processes started
                here and closed before ``tune()`` returns.
            store (Store, str, None, False): the shared cache (see :func:`arlo_dag.blocks.pipeline.resolve_store`).
            resume (bool, True): continue what the run directory already holds (the trial table and, for
                Optuna, the study) when it was made for the same problem; False: move it aside and start
                afresh.
            run_dir (str, None): when given, the run directory becomes ``<run_dir>/<obj_name>`` (the CLI's
                ``--run-dir``); give the same one to resume.

        Returns:
            tuple: ``(best_agent, best_agent_eval)``: the best block, learnt, and its tuning score
            (mean over seeds).  ``(None, None)`` when no trial succeeded.

        Raises:
            ArloValueError, ArloTypeError, HyperParameterError, PipelineConsistencyError,
            CapabilityError: bad input, before any trial.
        """

        self._check_before_tuning()
        if run_dir is not None:
            self.run_dir = os.path.join(run_dir, self.obj_name)
        self._summary = {}
        self.store = resolve_store(store)
        own = None
        if executor is None and self.n_jobs > 1 and self.block_to_opt.is_parametrised:
            own = self._own_executor()
        self.executor = executor or own or SerialExecutor(progress=False)
        try:
            return self._tune(train_data, env, resume)
        finally:
            if own is not None:
                own.close()
                self.executor = SerialExecutor(progress=False)

    def _own_executor(self):
        """The executor of ``n_jobs`` parallel workers that :meth:`tune` starts (and closes) itself."""

        if self.job_type == "thread":
            self.logger.info(f"Tuner '{self.obj_name}': job_type 'thread': trials still run on {self.n_jobs} worker "
                             "processes (stages seed process-wide generators, so trials sharing a process would "
                             "not be reproducible).")
        self.logger.info(f"Tuner '{self.obj_name}': n_jobs={self.n_jobs}: starting a Dask LocalCluster of "
                         f"{self.n_jobs} worker processes for the trials.")
        return DaskExecutor(n_workers=self.n_jobs)

    def _tune(self, train_data, env, resume):
        self.is_tune_successful = False
        if not self.block_to_opt.is_parametrised:
            self.logger.info(f"'{self.block_to_opt.obj_name}' has 'is_parametrised' False: it is learnt once.")
            agent = copy.deepcopy(self.block_to_opt)
            res = run_trial(0, agent, self._inputs(self._tuning_seeds(), train_data, env), self._tuning_seeds(),
                            self.eval_metric, self.store)
            if res.status != "complete":
                self.logger.error(f"learning '{agent.obj_name}' failed: {res.error}")
                return None, None
            return self._learn_agent(agent, res, train_data, env), res.eval_mean
        self.seeds = self._tuning_seeds()
        self.inputs = self._inputs(self.seeds, train_data, env)
        first_data, first_env = self.inputs[0]
        probe = copy.deepcopy(self.block_to_opt)
        probe.pre_learn_check(train_data=first_data, env=first_env)
        self._bind_run_dir(train_data, env, resume)
        os.makedirs(os.path.join(self.run_dir, AGENTS_DIR), exist_ok=True)
        self._pool = TrialPool(self.executor)
        self._shared_inputs = self._pool.share(self.inputs)
        self._load_or_reset_rows(resume)
        self._bar = None
        self.n_trials_run = 0
        self._since_save = 0
        start = time.perf_counter()
        try:
            self._search()
        finally:
            if self._bar is not None:
                self._bar.close()
            self._write_tables(parquet=True)
        self.tuning_seconds = time.perf_counter() - start
        return self._finish(train_data, env)

    # -- inputs and seeds ------------------------------------------------------------------------------------
    def _tuning_seeds(self):
        return _derived_seeds(self.seeder, 1, self.n_seeds)

    def _holdout_seeds(self):
        return _derived_seeds(self.seeder, 2, self.n_holdout_seeds)

    def _inputs(self, seeds, train_data, env):
        """One ``(train_data, env)`` per seed, from the input loader (the same for every trial)."""
        out = []
        for seed in seeds:
            datasets, envs = self.input_loader.get_input(blocks=[self.block_to_opt], n_inputs_to_load=1,
                                                         train_data=train_data, env=env, seed=seed)
            out.append((datasets[0] if datasets else None, envs[0] if envs else None))
        return out

    # -- trials ----------------------------------------------------------------------------------------------
    def make_agent(self, hps):
        """A deep copy of ``block_to_opt`` with the hyper-parameters ``hps`` (``{key: HyperParameter}``)."""
        agent = copy.deepcopy(self.block_to_opt)
        params = agent.get_params()
        for key, hp in hps.items():
            params[key] = copy.deepcopy(hp)
        agent.set_params(params)
        return agent

    def _launch(self, number, hps, extra=None):
        """Submit trial ``number`` with hyper-parameters ``hps``; ``extra`` goes to its table row."""
        agent = self.make_agent(hps)
        self._in_flight = getattr(self, "_in_flight", {})
        self._in_flight[number] = (agent, dict(extra or {}), time.time())
        self._pool.submit(number, run_trial, number, agent, self._shared_inputs, self.seeds, self.eval_metric,
                          self.store)

    def _collect(self):
        """Wait for one trial; record it; return ``(number, TrialResult)``."""
        number, res = self._pool.next_done(failed=self._lost_trial)
        agent, extra, started = self._in_flight.pop(number)
        self._record(number, agent, res, extra, started)
        return number, res

    def _lost_trial(self, number, exc):
        return TrialResult(number=number, status="failed", seeds=list(self.seeds),
                           error=f"{type(exc).__name__}: {exc} (the task could not be run on the cluster)")

    def _record(self, number, agent, res, extra, started):
        self.n_trials_run += 1
        row_params = self._row_params({k: hp for k, hp in agent.get_params().items() if k in self._tuned_keys()})
        if res.status != "complete":
            self.logger.warning(f"trial {number} failed: {res.error}")
        agent.block_eval = res.eval_mean if res.status == "complete" else None
        is_best = res.status == "complete" and _better(self.eval_metric, res.eval_mean, self.best_trial)
        self._since_save += 1
        periodic = self._since_save >= self.output_save_periodicity
        agent_file = None
        if is_best or periodic:  # saved before its row is written: a row never names a missing file
            agent_file = f"{AGENTS_DIR}/{self._agent_file_name(number, extra)}"
            self._save_agent(agent, agent_file)
        row = {"trial": number, **extra, "status": res.status, "eval_mean": res.eval_mean,
               "eval_std": res.eval_std, "n_seeds": len(res.seeds), "seeds": json.dumps(res.seeds),
               "per_seed_evals": json.dumps(res.evals), "duration_s": time.time() - started,
               "worker_seconds": res.seconds, "stage_seconds": res.stage_seconds, "cache_hits": res.hits,
               "cache_misses": res.misses, "worker": res.worker, "error": res.error,
               "stages_run": json.dumps([r["name"] for recs in res.records for r in recs
                                         if "name" in r and r["status"] != "hit"]),
               "finished_at": datetime.datetime.now().isoformat(timespec="seconds"), "agent_file": agent_file,
               **row_params}
        self._put_row(row)
        if is_best:
            self.best_trial = row
            self._best_hps = {k: copy.deepcopy(hp) for k, hp in agent.get_params().items()}
            self._save_agent(agent, "best_agent.pkl")
        if periodic:
            self._since_save = 0
            self._write_tables(parquet=True)
        else:
            self._write_tables(parquet=False)
        self._tick(res)

    def _agent_file_name(self, number, extra):
        """The file name (in ``agents/``) of trial ``number``'s saved agent: ``trial_00017.pkl``, or
        ``gen_003_agent_02_trial_00017.pkl`` for a trial with a generation and an agent index."""
        if extra.get("generation") is not None and extra.get("agent") is not None:
            return f"gen_{int(extra['generation']):03d}_agent_{int(extra['agent']):02d}_trial_{number:05d}.pkl"
        return f"trial_{number:05d}.pkl"

    def _row_params(self, hps):
        """The table columns of the hyper-parameters ``hps``: ``param:<key>`` (numbers as they are, other
        values in a readable form) and, for a categorical, ``param_index:<key>`` (its index into
        ``possible_values``, what the best configuration is rebuilt from)."""

        out = {}
        for key, hp in hps.items():
            value = hp.current_actual_value
            out[f"{PARAM}{key}"] = readable_choice(value)
            if isinstance(hp, Categorical) and hp.possible_values is not None:
                index = choice_index(hp, value)
                if index is None:  # cannot happen for a validated value; never record a wrong index
                    raise ArloValueError(f"Tuner '{self.obj_name}': value {value!r} of '{key}' is not one of its "
                                         "'possible_values'.")
                out[f"{PARAM_INDEX}{key}"] = index
        return out

    def _put_row(self, row):
        """Add ``row`` to the table (replacing an older row of the same trial number) and append it to
        ``trials.jsonl``."""
        for i, old in enumerate(self.trial_rows):
            if old["trial"] == row["trial"]:
                self.trial_rows[i] = row
                break
        else:
            self.trial_rows.append(row)
        with open(os.path.join(self.run_dir, "trials.jsonl"), "a", encoding="utf-8") as fh:
            fh.write(json.dumps(row, default=str) + "\n")

    def _tuned_keys(self):
        if not hasattr(self, "_tuned_keys_cache"):
            self._tuned_keys_cache = set(self.tuned_hyperparameters())
        return self._tuned_keys_cache

    def _save_agent(self, agent, name):
        path = os.path.join(self.run_dir, name)
        tmp = path + ".tmp"
        with open(tmp, "wb") as fh:
            cloudpickle.dump(agent, fh)
        os.replace(tmp, path)
        return path

    # -- table -----------------------------------------------------------------------------------------------
    def _load_or_reset_rows(self, resume):
        """Load the trial table of the run directory (bound to this problem by :meth:`_bind_run_dir`)."""
        path = os.path.join(self.run_dir, "trials.jsonl")
        self.trial_rows, self.best_trial = [], None
        if resume and self._resumable() and os.path.exists(path):
            by_number = {}
            with open(path, encoding="utf-8") as fh:
                for line in fh:
                    line = line.strip()
                    if line:
                        try:
                            row = json.loads(line)
                        except ValueError:  # a line cut by a crash
                            continue
                        by_number[row["trial"]] = row
            self.trial_rows = [by_number[k] for k in sorted(by_number)]
            self._rewrite_rows()
        elif os.path.exists(path):
            os.remove(path)
        self._update_best_from_rows()

    def _update_best_from_rows(self):
        self.best_trial = None
        for row in self.trial_rows:
            if row["status"] == "complete" and _better(self.eval_metric, row["eval_mean"], self.best_trial):
                self.best_trial = row

    def _rewrite_rows(self):
        """Write ``trials.jsonl`` again from the rows in memory (atomically)."""
        path = os.path.join(self.run_dir, "trials.jsonl")
        with open(path + ".tmp", "w", encoding="utf-8") as fh:
            for row in self.trial_rows:
                fh.write(json.dumps(row, default=str) + "\n")
        os.replace(path + ".tmp", path)

    def _resumable(self):
        """True for tuners that continue a previous run of the same problem (both tuners do)."""
        return True

    # -- the problem and its run directory -------------------------------------------------------------------
    def _sampler_settings(self):
        """The tuner's search settings that are part of the problem (override; JSON-able values)."""
        return {"tuner": type(self).__name__}

    def _extra_problem_parts(self):
        """More parts of the problem, ``{name: (identity, description)}`` (override)."""
        return {}

    def problem(self, train_data=None, env=None):
        """The fingerprint of this tuning problem and its parts (see :mod:`arlo_dag.tuners.identity`)."""
        return problem_identity(self, train_data, env, self._sampler_settings(), self._extra_problem_parts())

    def _problem_extras(self, old):
        """Extra fields of ``problem.json`` (Optuna: the study name); ``old`` is the resumed problem or None."""
        return {}

    def _bind_run_dir(self, train_data, env, resume):
        """Make ``self.run_dir`` hold this problem's run directory.

        - no directory (or an empty one): start it;
        - one made for the same problem (same fingerprint): resume it (unless ``resume`` is False);
        - one made for another problem, or without ``problem.json``: move it aside, untouched, to
          ``<run_dir>.<its fingerprint[:8]>`` (``.unversioned`` without one), say why, and start afresh
          -- or move back the directory an earlier run of this same problem was moved aside to.
        """
        problem = self.problem(train_data, env)
        self.problem_fingerprint = problem["fingerprint"]
        if problem["unhashable"]:
            self.logger.warning(f"Tuner '{self.obj_name}': the tuning problem cannot be fingerprinted ("
                                + "; ".join(f"{k}: {v}" for k, v in problem["unhashable"].items())
                                + "): it is never resumed, each run starts a new study.")
        run_dir = os.path.normpath(self.run_dir)
        old = read_problem(run_dir) if os.path.isdir(run_dir) else None
        occupied = os.path.isdir(run_dir) and bool(os.listdir(run_dir))
        if occupied and old is not None and old["fingerprint"] == problem["fingerprint"] and resume:
            self.resumed_problem = True
            extras = self._problem_extras(old)
            self.problem_record = write_problem(run_dir, {**old, **problem}, last_resumed=_now(), **extras)
            return
        if occupied:
            moved_to = self._move_aside(run_dir, old)
            if old is not None and old["fingerprint"] == problem["fingerprint"]:
                self.logger.info(f"Tuner '{self.obj_name}': resume=False: the previous run of this problem was moved to "
                                 f"'{moved_to}'; a new study starts in '{run_dir}'.")
            else:
                why = explain_changes(old, problem)
                self.logger.warning(f"Tuner '{self.obj_name}': the tuning problem changed since the run in "
                                    f"'{run_dir}' (" + "; ".join(why) + f"): that run was moved, untouched, to "
                                    f"'{moved_to}', and a new study starts.")
        earlier = f"{run_dir}.{problem['fingerprint'][:8]}"
        again = read_problem(earlier) if resume and os.path.isdir(earlier) else None
        if again is not None and again["fingerprint"] == problem["fingerprint"]:
            if os.path.isdir(run_dir):
                os.rmdir(run_dir)  # empty
            os.replace(earlier, run_dir)
            self.logger.warning(f"Tuner '{self.obj_name}': this problem was tuned before; its run directory "
                                f"'{earlier}' is moved back to '{run_dir}' and resumed.")
            self.resumed_problem = True
            self.problem_record = write_problem(run_dir, {**again, **problem}, last_resumed=_now(),
                                                **self._problem_extras(again))
            return
        os.makedirs(run_dir, exist_ok=True)
        self.resumed_problem = False
        self.problem_record = write_problem(run_dir, problem, obj_name=self.obj_name, created=_now(),
                                            last_resumed=None, **self._problem_extras(None))

    def _move_aside(self, run_dir, old):
        stem = f"{run_dir}.{old['fingerprint'][:8]}" if old is not None else f"{run_dir}.unversioned"
        target, k = stem, 2
        while os.path.exists(target):
            target, k = f"{stem}.{k}", k + 1
        os.replace(run_dir, target)
        return target

    def trials_dataframe(self):
        """The trial table as a pandas DataFrame (one row per finished trial)."""
        import pandas as pd

        df = pd.DataFrame(self.trial_rows)
        for col in df.columns:
            if df[col].dtype == object:
                values = df[col].dropna()
                if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                    df[col] = df[col].map(lambda v: None if v is None else str(v))
        return df

    def _write_tables(self, parquet):
        if not self.trial_rows or not os.path.isdir(self.run_dir):
            return
        df = self.trials_dataframe()
        tmp = os.path.join(self.run_dir, "trials.csv.tmp")
        df.to_csv(tmp, index=False)
        os.replace(tmp, os.path.join(self.run_dir, "trials.csv"))
        if parquet:
            tmp = os.path.join(self.run_dir, "trials.parquet.tmp")
            df.to_parquet(tmp, index=False)
            os.replace(tmp, os.path.join(self.run_dir, "trials.parquet"))

    # -- progress --------------------------------------------------------------------------------------------
    def _expected_trials(self):
        return None

    def _tick(self, res):
        if not self.progress or self.verbosity == 0:
            return
        if self._bar is None:
            from tqdm.auto import tqdm

            done = len(self.trial_rows) - 1
            self._bar = tqdm(total=self._expected_trials(), initial=done, unit="trial", desc=self.obj_name,
                             dynamic_ncols=True)
        self._bar.update(1)
        if self.best_trial is not None:
            self._bar.set_postfix(best=f"{self.best_trial['eval_mean']:.4g}", last=f"{res.eval_mean:.4g}")

    # -- the search itself -----------------------------------------------------------------------------------
    @abstractmethod
    def _search(self):
        """Run the trials (with :meth:`_launch` / :meth:`_collect`)."""

    # -- the end ---------------------------------------------------------------------------------------------
    def _best_hps_from_row(self, row):
        """The tuned hyper-parameters of a table row: categoricals by ``param_index:<key>`` into
        ``possible_values`` (so lists and objects are rebuilt exactly), numbers by ``param:<key>``."""

        out = {}
        for key, hp in self.tuned_hyperparameters().items():
            if isinstance(hp, Categorical):
                index = row.get(f"{PARAM_INDEX}{key}")
                if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                        or not 0 <= index < len(hp.possible_values):
                    raise ArloValueError(f"Tuner '{self.obj_name}': the trial table has no valid index "
                                         f"'{PARAM_INDEX}{key}' ({index!r}) into the {len(hp.possible_values)} "
                                         f"'possible_values' of '{key}'.")
                out[key] = hp.with_value(hp.possible_values[int(index)])
            else:
                out[key] = hp.with_value(row.get(f"{PARAM}{key}"))
        return out

    def _row_params_of(self, row):
        """``{key: readable value}`` of a table row."""
        return {k[len(PARAM):]: v for k, v in row.items() if k.startswith(PARAM)}

    def _learn_agent(self, agent, res, train_data, env):
        """Learn ``agent`` on the first tuning seed's input (cache hits) and set its ``block_eval``."""

        data, env_ = self._inputs(self._tuning_seeds()[:1], train_data, env)[0]
        seed_agent(agent, res.seeds[0], self.eval_metric)
        agent.learn(train_data=data, env=env_, store=self.store, executor=None, progress=False)
        agent.block_eval = res.eval_mean
        return agent

    def _finish(self, train_data, env):
        if self.best_trial is None:
            self.logger.error(f"Tuner '{self.obj_name}': no trial succeeded.")
            return None, None
        record = getattr(self, "problem_record", None) or {}
        hps = self._best_hps_from_row(self.best_trial)
        best = self.make_agent({k: hp for k, hp in hps.items() if k in self._tuned_keys()})
        seeds = json.loads(self.best_trial["seeds"])
        best_res = TrialResult(number=self.best_trial["trial"], status="complete", seeds=seeds,
                               eval_mean=self.best_trial["eval_mean"])
        self.best_agent = self._learn_agent(best, best_res, train_data, env)
        self.best_agent_eval = float(self.best_trial["eval_mean"])
        self._holdout_evaluation(best, train_data, env)
        self._save_agent(self.best_agent, "best_agent.pkl")
        summary = {"tuner": type(self).__name__, "obj_name": self.obj_name, "direction": self.eval_metric.direction,
                   "n_trials": len(self.trial_rows), "n_trials_run_this_call": self.n_trials_run,
                   "n_failed": sum(r["status"] != "complete" for r in self.trial_rows),
                   "best_trial": self.best_trial["trial"], "best_eval_mean": self.best_agent_eval,
                   "best_eval_std_over_seeds": self.best_trial["eval_std"], "tuning_seeds": seeds,
                   "best_params": self._row_params_of(self.best_trial),
                   "best_params_index": {k[len(PARAM_INDEX):]: v for k, v in self.best_trial.items()
                                         if k.startswith(PARAM_INDEX)},
                   "problem_fingerprint": getattr(self, "problem_fingerprint", None),
                   "holdout": self.holdout, "tuning_seconds": getattr(self, "tuning_seconds", None),
                   "created": record.get("created"), "last_resumed": record.get("last_resumed"),
                   "finished": _now(), "best_agent_file": "best_agent.pkl",
                   "best_trial_agent_file": self.best_trial.get("agent_file")}
        self._summary = summary
        with open(os.path.join(self.run_dir, "summary.json"), "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=2, default=str)
        if self.create_heatmap:
            try:
                self.heatmap_path = self.create_explanatory_heatmap_hyperparameters()
            except Exception as exc:  # the heatmap is an extra: never lose the tuning for it
                self.logger.warning(f"the heatmap could not be drawn: {type(exc).__name__}: {exc}")
        self.is_tune_successful = True
        self.logger.info(f"best trial {self.best_trial['trial']}: {self.best_agent_eval:.6g} (tuning), "
                         + (f"{self.holdout['eval_mean']:.6g} +- {self.holdout['eval_std']:.3g} on "
                            f"{len(self.holdout['seeds'])} held-out seeds" if self.holdout else "no held-out seeds"))
        return self.best_agent, self.best_agent_eval

    @property
    def create_explanatory_heatmap(self):
        """ARLO's name for :attr:`create_heatmap`."""
        return self.create_heatmap

    @create_explanatory_heatmap.setter
    def create_explanatory_heatmap(self, value):
        self.create_heatmap = bool(value)

    def summary(self):
        """What the last :meth:`tune` found (also in ``summary.json``): best trial, params, held-out check."""
        return dict(getattr(self, "_summary", {}) or {})

    def _holdout_evaluation(self, best, train_data, env):
        """Re-evaluate ``best`` on the held-out seeds, one task per seed, in parallel."""
        self.holdout = None
        seeds = self._holdout_seeds()
        if not seeds:
            return
        inputs = self._inputs(seeds, train_data, env)
        pool = TrialPool(self.executor)
        for i, (seed, inp) in enumerate(zip(seeds, inputs)):
            pool.submit(i, run_trial, -1, best, [inp], [seed], self.eval_metric, self.store)
        results = [pool.next_done(failed=lambda tag, exc: TrialResult(number=-1, status="failed", error=str(exc)))[1]
                   for _ in seeds]
        evals = [r.eval_mean for r in results if r.status == "complete"]
        self.holdout = {"seeds": seeds, "per_seed_evals": evals,
                        "eval_mean": float(np.mean(evals)) if evals else math.nan,
                        "eval_std": float(np.std(evals)) if evals else math.nan,
                        "n_failed": sum(r.status != "complete" for r in results),
                        "tuning_eval_mean": self.best_agent_eval}

    def create_explanatory_heatmap_hyperparameters(self, grid_points=20):
        """Draw ``heatmap_hyperparameters.html`` in the run directory (see :mod:`arlo_dag.tuners.heatmap`).

        Returns:
            str or None: the file written, or None when there are too few numeric tuned
            hyper-parameters (2 needed) or complete trials (3 needed).
        """

        if self.best_trial is None:
            raise ArloValueError(f"Tuner '{self.obj_name}': no complete trial yet: call tune() before "
                                 "create_explanatory_heatmap_hyperparameters().")
        best_params = self._row_params_of(self.best_trial)
        return create_explanatory_heatmap(self.trial_rows, self.tuned_hyperparameters(), best_params,
                                          os.path.join(self.run_dir, "heatmap_hyperparameters.html"),
                                          title=f"{self.obj_name}: predicted {self.eval_metric.obj_name}",
                                          grid_points=grid_points, seed=self.seeder, logger=self.logger)
