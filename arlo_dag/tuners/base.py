"""The :class:`Tuner` base: checks, run directory, inputs and seeds, the end of a tuning.

A tuner is three jobs, each in its own module:

- a **search strategy** (:mod:`arlo_dag.tuners.strategy`: ``ask`` a batch / ``tell`` results /
  ``is_done``), which a subclass returns from :meth:`Tuner._make_strategy` (Optuna's samplers, DEAP);
- the **trial ledger** (:mod:`arlo_dag.tuners.ledger`): the table, resume, the best trial and the one
  tie-break (:meth:`Metric.improves_on`);
- the **artefacts** (:mod:`arlo_dag.tuners.artefacts`): saved agents, ``summary.json``, the plots, the bar;

and the driver (:mod:`arlo_dag.tuners.driver`) runs the strategy's candidates on the executor, one per
worker, longest first, duplicates once.  Here:

- only ``is_parametrised`` blocks are tuned (others are learnt once and returned);
- every trial runs :func:`~arlo_dag.tuners.trials.run_trial` once per seed of ``n_seeds`` (its
  evaluation is the mean over seeds, the spread is kept);
- the run directory is bound to a fingerprint of the tuning problem (:mod:`arlo_dag.tuners.rundir`);
- at the end the best configuration is re-evaluated on ``n_holdout_seeds`` seeds never used in the
  tuning, reported beside its tuning score in ``summary.json``, and the plots are drawn.
"""

import copy
import os
import time
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from arlo_dag.blocks.kinds import FeatureEngineering, ModelGeneration
from arlo_dag.blocks.pipeline import RLPipeline
from arlo_dag.core.errors import ArloTypeError, ArloValueError, HyperParameterError
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.engine.executor import DaskExecutor, SerialExecutor
from arlo_dag.engine.metric import Metric
from arlo_dag.engine.run import resolve_store
from arlo_dag.tuners.artefacts import AGENTS_DIR, TuningProgress, draw_heatmap, heatmap_flag
from arlo_dag.tuners.driver import TrialDriver
from arlo_dag.tuners.finish import finish, learn_agent
from arlo_dag.tuners.identity import flat_names, problem_identity
from arlo_dag.tuners.ledger import PARAM, PARAM_INDEX, TrialLedger
from arlo_dag.tuners.rundir import bind_run_dir
from arlo_dag.tuners.strategy import Candidate, SearchStrategy
from arlo_dag.tuners.studies import free_study_name
from arlo_dag.tuners.trials import TrialPool, TrialResult, run_trial
from arlo_dag.units.hyperparameter import HyperParameter
from arlo_dag.units.input_loaders import InputLoader

__all__ = ["Tuner", "DEFAULT_RUNS_DIR", "AGENTS_DIR", "PARAM", "PARAM_INDEX"]

DEFAULT_RUNS_DIR = "arlo_runs"


def _derived_seeds(seeder: int, stream: int, n: int) -> list[int]:
    """``n`` seeds (< 2**31) from the stream ``stream`` of ``seeder``: disjoint streams for tuning/held-out."""
    state = np.random.SeedSequence([int(seeder), int(stream)]).generate_state(max(n, 1), dtype=np.uint32)
    return [int(s) % (2**31 - 1) for s in state[:n]]


class Tuner(AbstractUnit, ABC):
    """Base of the tuners (:class:`~arlo_dag.tuners.optuna_tuner.TunerOptuna`,
    :class:`~arlo_dag.tuners.genetic.TunerGenetic`): all they share apart from their search strategy.

    Args:
        block_to_opt (Block): a FeatureEngineering or ModelGeneration block, or an RLPipeline.
        eval_metric (Metric): ranks the trials (its ``direction`` is the tuning direction).
        input_loader (InputLoader): makes each trial's ``train_data`` / ``env``.
        obj_name (str): the tuner's name; also the name of its run directory.
        output_save_periodicity (int, 25): save the agent every this many trials (and every new best).
        n_seeds (int, 1): beyond ARLO: seeds per trial; the trial's evaluation is their mean.
        n_holdout_seeds (int, 3): beyond ARLO: seeds, never used while tuning, on which the best
            configuration is re-evaluated at the end (0: skip).
        run_dir (str, None): the run directory; default ``<checkpoint_log_path or 'arlo_runs'>/<obj_name>``
            (see :mod:`arlo_dag.tuners.rundir`; ``tune(run_dir=D)`` makes it ``D/<obj_name>``).  It is
            stable (no time stamp) so that the same command finds and resumes it.
        create_heatmap (bool, True): draw the hyper-parameter heatmap at the end (the reference's
            ``tune()`` always draws it); False also leaves the heatmap and the fANOVA importances out of
            ``report.html`` (its two fitted sections; ``write_report(run_dir)`` draws them later).
        create_explanatory_heatmap (bool, None): ARLO's name for ``create_heatmap`` (ARLO's code
            defaults it to False); giving both with different values raises.
        progress (bool, True): a progress bar of trials with the best value so far (never shown at
            ``verbosity`` 0).  ``progress`` and ``verbosity`` are read when :meth:`tune` starts: setting
            ``tuner.progress`` or ``tuner.verbosity`` (or :meth:`update_verbosity`) before it is honoured.
        storage (str or optuna storage, 'journal'): where the Optuna study lives (see
            :mod:`arlo_dag.tuners.studies`): 'journal', 'sqlite' or an Optuna storage URL.
        n_jobs (int, 1), job_type (str, 'process'): with no ``executor`` given to :meth:`tune`,
            ``n_jobs > 1`` runs the trials on that many parallel worker processes (a Dask
            ``LocalCluster`` started by ``tune()`` and closed when it returns).  ``job_type='thread'``
            runs them on worker processes too: stages seed process-wide generators (numpy's, torch's),
            so trials sharing a process would not be reproducible.
        seeder (int, 2): the tuner's seed: the tuning and held-out seeds are drawn from it, and the
            search strategies are seeded with it.
        **unit_args: the other :class:`AbstractUnit` arguments (``log_mode``, ``checkpoint_log_path``,
            ``verbosity``, ``n_jobs``, ``job_type``) by keyword.

    Members:
        trial_rows (list[dict]): the trial table, in trial order; best_trial (dict or None): its best row;
        n_trials_run (int): rows written by the last ``tune()`` (duplicates included);
        n_evaluations_run (int): trials it actually ran on a worker; study_name (str): the study's name
        (``<obj_name>-<problem fingerprint[:12]>``, or ``requested_study_name`` when set before a new study).

    Raises:
        ArloTypeError: ``block_to_opt`` is not a FeatureEngineering / ModelGeneration block or an
            RLPipeline, ``eval_metric`` not a Metric, ``input_loader`` not an InputLoader, or a heatmap
            flag not a bool.
        ArloValueError: ``output_save_periodicity`` or ``n_seeds`` < 1, ``n_holdout_seeds`` < 0 (or not
            ints), an empty ``storage``, or the two heatmap flags disagree.
    """

    # set by tune() (declared here for the type checker): the tuning seeds, one (train_data, env) per seed and
    # their copy shared with the cluster; the store, the executor and the trial pool of the running tuning
    seeds: list[int]
    inputs: list[tuple[Any, Any]]
    shared_inputs: Any
    store: Any
    executor: Any
    trial_pool: TrialPool | None

    def __init__(self, block_to_opt: Any, eval_metric: Metric, input_loader: InputLoader, obj_name: str,
                 seeder: int = 2, output_save_periodicity: int = 25, n_seeds: int = 1, n_holdout_seeds: int = 3,
                 run_dir: str | None = None, create_heatmap: bool | None = None, progress: bool = True,
                 create_explanatory_heatmap: bool | None = None, storage: Any = "journal",
                 **unit_args: Any) -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, **unit_args)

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
        if isinstance(storage, str) and not storage:
            raise ArloValueError(f"Tuner '{obj_name}': 'storage' must be 'journal', 'sqlite' or a storage URL.")
        self.block_to_opt: Any = block_to_opt  # the checked union above; its attributes differ by kind
        self.eval_metric = eval_metric
        self.input_loader = input_loader
        self.output_save_periodicity = int(output_save_periodicity)
        self.n_seeds = int(n_seeds)
        self.n_holdout_seeds = int(n_holdout_seeds)
        self.run_dir: str = run_dir or os.path.join(self.checkpoint_log_path or DEFAULT_RUNS_DIR, obj_name)
        self.create_heatmap = heatmap_flag(obj_name, create_heatmap, create_explanatory_heatmap)
        self.progress = bool(progress)
        self.storage: Any = storage
        self.plotly_js = "file"  # how the pages load Plotly: 'file' (one shared plotly.min.js) or 'cdn'
        self.is_tune_successful = False
        self.best_agent: Any = None
        self.best_agent_eval: float | None = None
        self.holdout: dict[str, Any] | None = None
        self.heatmap_path: str | None = None
        self.n_trials_run = 0
        self.n_evaluations_run = 0
        self.tuning_seconds: float | None = None
        self.problem_fingerprint: str | None = None
        self.problem_record: dict[str, Any] = {}
        self.resumed_problem = False
        self.study_name: str | None = None
        self.requested_study_name: str | None = None  # the CLI's --study-name: the name of a new study (a resumed one keeps its)
        self.seeds, self.inputs, self.shared_inputs = [], [], None
        self.store, self.executor, self.trial_pool = None, SerialExecutor(progress=False), None
        self.progress_bar = TuningProgress(False, None, 0, obj_name)
        self._summary: dict[str, Any] = {}
        self.ledger = self._new_ledger()

    # -- checks ----------------------------------------------------------------------------------------------
    def is_metric_consistent_with_input_loader(self) -> bool:
        """True when the input loader returns what the metric needs (dataset and/or env)."""
        if self.eval_metric.requires_dataset and not self.input_loader.returns_dataset:
            return False
        if self.eval_metric.requires_env and not self.input_loader.returns_env:
            return False
        return True

    def tuned_hyperparameters(self) -> dict[str, HyperParameter]:
        """``{key: HyperParameter}`` of the ``to_mutate`` hyper-parameters of ``block_to_opt``."""
        return {k: hp for k, hp in (self.block_to_opt.get_params() or {}).items() if hp.to_mutate}

    def flat_names(self) -> dict[str, str]:
        """``{key: flat name}`` of the tuned hyper-parameters: the table's ``param:<flat name>`` columns and the
        studies' parameter names, the same for every tuner (``<block obj_name>.<hp key>``)."""
        return flat_names(self.block_to_opt, self.tuned_hyperparameters())

    def _new_ledger(self) -> TrialLedger:
        return TrialLedger(self.run_dir, self.eval_metric, self.tuned_hyperparameters(), self.flat_names(),
                           self.obj_name, score="eval_iqm" if getattr(self, "objective", "mean") == "iqm" else "eval_mean")

    def _check_before_tuning(self) -> None:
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

    def _check_specific(self) -> None:
        """Tuner-specific checks before any trial (override)."""

    def update_verbosity(self, new_verbosity: int) -> None:
        """Set the verbosity of the tuner, its block and its input loader."""
        super().update_verbosity(new_verbosity)
        self.block_to_opt.update_verbosity(new_verbosity)
        self.input_loader.update_verbosity(new_verbosity)

    # -- entry point -----------------------------------------------------------------------------------------
    def tune(self, train_data: Any = None, env: Any = None, *, executor: Any = None, store: Any = None,
             resume: bool = True, run_dir: str | None = None) -> tuple[Any, float | None]:
        """Tune ``block_to_opt`` on inputs made by the input loader from ``train_data`` / ``env``.

        Args:
            train_data (TabularDataSet, None), env (BaseEnvironment or EnvSpec, None): the original inputs.
            executor (SerialExecutor or DaskExecutor, None): where trials run; default serial, or, when
                the tuner's ``n_jobs`` > 1, a Dask ``LocalCluster`` of ``n_jobs`` worker processes started
                here and closed before ``tune()`` returns.
            store (Store, str, None, False): the shared cache (see :func:`arlo_dag.engine.run.resolve_store`).
            resume (bool, True): continue what the run directory already holds (the trial table and the
                study) when it was made for the same problem; False: move it aside and start afresh.
            run_dir (str, None): when given, the run directory becomes ``<run_dir>/<obj_name>`` (the CLI
                passes its run's directory here); give the same one to resume.

        Returns:
            tuple: ``(best_agent, best_agent_eval)``: the best block, learnt, and its tuning score
            (mean over seeds).  ``(None, None)`` when no trial succeeded.

        Raises:
            ArloValueError, ArloTypeError, HyperParameterError, PipelineConsistencyError,
            CapabilityError: bad input, before any trial.
        """

        self._check_before_tuning()
        self.update_verbosity(self.verbosity)  # a verbosity set as an attribute reaches the loggers too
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

    def _own_executor(self) -> DaskExecutor:
        """The executor of ``n_jobs`` parallel workers that :meth:`tune` starts (and closes) itself."""

        if self.job_type == "thread":
            self.logger.info(f"Tuner '{self.obj_name}': job_type 'thread': trials still run on {self.n_jobs} worker "
                             "processes (stages seed process-wide generators, so trials sharing a process would "
                             "not be reproducible).")
        self.logger.info(f"Tuner '{self.obj_name}': n_jobs={self.n_jobs}: starting a Dask LocalCluster of "
                         f"{self.n_jobs} worker processes for the trials.")
        return DaskExecutor(n_workers=self.n_jobs)

    def _tune(self, train_data: Any, env: Any, resume: bool) -> tuple[Any, float | None]:
        self.is_tune_successful = False
        self.n_trials_run = self.n_evaluations_run = 0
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
        copy.deepcopy(self.block_to_opt).pre_learn_check(train_data=first_data, env=first_env)
        problem = self.problem(train_data, env)
        self.problem_fingerprint = problem["fingerprint"]
        if problem["unhashable"]:
            self.logger.warning(f"Tuner '{self.obj_name}': the tuning problem cannot be fingerprinted ("
                                + "; ".join(f"{k}: {v}" for k, v in problem["unhashable"].items())
                                + "): it is never resumed, each run starts a new study.")
        self.resumed_problem, self.problem_record = bind_run_dir(self.run_dir, problem, resume, self.logger,
                                                                 self.obj_name, self._problem_extras)
        os.makedirs(os.path.join(self.run_dir, AGENTS_DIR), exist_ok=True)
        self.trial_pool = TrialPool(self.executor)
        self.shared_inputs = self.trial_pool.share(self.inputs)
        self.ledger = self._new_ledger()
        self.ledger.load(resume)
        strategy = self._make_strategy()
        start = time.perf_counter()
        self.progress_bar = TuningProgress(self.progress and self.verbosity > 0, strategy.expected_trials,
                                           len(self.ledger.rows), self.obj_name)
        driver = TrialDriver(self, strategy)
        try:
            driver.run()
        finally:
            self.n_evaluations_run = driver.n_evaluations
            self.progress_bar.close()
            self.ledger.write_tables(parquet=True)
        self.tuning_seconds = time.perf_counter() - start
        return self._finish(train_data, env)

    # -- the strategy ----------------------------------------------------------------------------------------
    @abstractmethod
    def _make_strategy(self) -> SearchStrategy:
        """The :class:`~arlo_dag.tuners.strategy.SearchStrategy` of this tuning (called in ``tune()``, after
        the ledger is loaded: ``self.ledger.rows`` holds the resumed table)."""

    def _on_row(self, row: dict[str, Any], candidate: Candidate) -> None:
        """Called after each row is written (override: the genetic tuner records it in its study)."""

    # -- inputs and seeds ------------------------------------------------------------------------------------
    def _tuning_seeds(self) -> list[int]:
        return _derived_seeds(self.seeder, 1, self.n_seeds)

    def _holdout_seeds(self) -> list[int]:
        return _derived_seeds(self.seeder, 2, self.n_holdout_seeds)

    def _inputs(self, seeds: list[int], train_data: Any, env: Any) -> list[tuple[Any, Any]]:
        """One ``(train_data, env)`` per seed, from the input loader (the same for every trial)."""
        out = []
        for seed in seeds:
            datasets, envs = self.input_loader.get_input(blocks=[self.block_to_opt], n_inputs_to_load=1,
                                                         train_data=train_data, env=env, seed=seed)
            out.append((datasets[0] if datasets else None, envs[0] if envs else None))
        return out

    def make_agent(self, hps: dict[str, HyperParameter]) -> Any:
        """A deep copy of ``block_to_opt`` with the hyper-parameters ``hps`` (``{key: HyperParameter}``)."""
        agent = copy.deepcopy(self.block_to_opt)
        params = agent.get_params()
        for key, hp in hps.items():
            params[key] = copy.deepcopy(hp)
        agent.set_params(params)
        return agent

    # -- the problem -----------------------------------------------------------------------------------------
    def _sampler_settings(self) -> dict[str, Any]:
        """The tuner's search settings that are part of the problem (override; JSON-able values)."""
        return {"tuner": type(self).__name__}

    def _extra_problem_parts(self) -> dict[str, tuple[Any, Any]]:
        """More parts of the problem, ``{name: (identity, description)}`` (override)."""
        return {}

    def problem(self, train_data: Any = None, env: Any = None) -> dict[str, Any]:
        """The fingerprint of this tuning problem and its parts (see :mod:`arlo_dag.tuners.identity`)."""
        return problem_identity(self, train_data, env, self._sampler_settings(), self._extra_problem_parts())

    def _problem_extras(self, old: dict[str, Any] | None) -> dict[str, Any]:
        """Extra fields of ``problem.json``: the study name (kept from ``old``, the resumed problem, if any)."""
        if old is not None and old.get("study_name"):
            self.study_name = old["study_name"]
        else:
            self.study_name = free_study_name(self.requested_study_name
                                              or f"{self.obj_name}-{str(self.problem_fingerprint)[:12]}",
                                              self.storage, self.run_dir, self.logger, self.obj_name)
        return {"study_name": self.study_name}

    # -- the table -------------------------------------------------------------------------------------------
    @property
    def trial_rows(self) -> list[dict[str, Any]]:
        """The trial table (a list of row dicts, in trial order)."""
        return self.ledger.rows

    @property
    def best_trial(self) -> dict[str, Any] | None:
        """The best row of the table (None before a complete trial)."""
        return self.ledger.best

    def trials_dataframe(self) -> Any:
        """The trial table as a pandas DataFrame (one row per finished trial, in trial order)."""
        return self.ledger.dataframe()

    def _best_hps_from_row(self, row: dict[str, Any]) -> dict[str, HyperParameter]:
        """The tuned hyper-parameters of a table row (see :meth:`TrialLedger.hps_of_row`)."""
        return self.ledger.hps_of_row(row)

    # -- the end ---------------------------------------------------------------------------------------------
    def _learn_agent(self, agent: Any, res: TrialResult, train_data: Any, env: Any) -> Any:
        """Learn ``agent`` on the first tuning seed's input (cache hits) and set its ``block_eval``."""
        return learn_agent(self, agent, res, train_data, env)

    def _finish(self, train_data: Any, env: Any) -> tuple[Any, float | None]:
        return finish(self, train_data, env)

    @property
    def create_explanatory_heatmap(self) -> bool:
        """ARLO's name for :attr:`create_heatmap`."""
        return self.create_heatmap

    @create_explanatory_heatmap.setter
    def create_explanatory_heatmap(self, value: bool) -> None:
        self.create_heatmap = bool(value)

    def summary(self) -> dict[str, Any]:
        """What the last :meth:`tune` found (also in ``summary.json``): best trial, params, held-out check."""
        return dict(self._summary)

    def create_explanatory_heatmap_hyperparameters(self, grid_points: int = 20) -> str | None:
        """Draw ``heatmap_hyperparameters.html`` in the run directory (see :func:`artefacts.draw_heatmap`).

        Args:
            grid_points (int, 20): the grid's points per axis.

        Returns:
            str or None: the file written, or None when too few numeric tuned hyper-parameters varied or
            too few trials completed.

        Raises:
            ArloValueError: before any complete trial.
        """
        return draw_heatmap(self, grid_points)
