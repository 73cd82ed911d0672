""":class:`TunerOptuna`: Optuna's samplers as a search strategy, with ask/tell and a resumable study.

:class:`OptunaStrategy` asks the study for one trial per free worker (the driver keeps one trial per
worker in flight) and tells it each result as soon as it is back; TPE uses ``constant_liar`` so that
trials asked while others run differ.  The study lives in the run directory (a journal file by
default, or SQLite; see :mod:`arlo_dag.tuners.studies`), which ``optuna-dashboard`` opens; running the
same command again loads it and goes on until ``n_trials`` trials have finished.  Its parameters are
the table's flat names and its objective is named after the metric.  A trial left running by a killed
driver is marked failed (listed in the study's user attribute ``arlo_interrupted_trials``, and not
counted) and its params are asked again, so its finished stages are cache hits.

The sampler itself is kept too: after each ask its state (its random generators, what it has drawn) is
written to ``optuna_sampler.pkl`` in the run directory with the number of trials asked so far, and a
resumed study continues from it (a trial asked after that state was written is not asked again as is:
the kept sampler draws it again in its turn).  A seeded
sampler created afresh would replay its start-up draws, proposing again the configurations already
finished; the kept one proposes what the uninterrupted tuning would have.

With a ``pruner``, each trial reports its online block's epochs from its worker to the study and the
pruner may stop it (:mod:`arlo_dag.tuners.pruning`): the study gets it as PRUNED, the table as
``status='pruned'`` and ``summary.json`` counts it (``n_pruned``).
"""

import os
import pickle
import time
from typing import Any

import numpy as np

from arlo_dag.core.errors import ArloValueError
from arlo_dag.engine.metric import Metric
from arlo_dag.tuners.artefacts import save_pickle
from arlo_dag.tuners.base import Tuner
from arlo_dag.tuners.hyperband import HyperbandStrategy, brackets, budget_key
from arlo_dag.tuners.pruning import EpochReporter, make_pruner, pruner_name, reporter_storage
from arlo_dag.tuners.spreads import iqm
from arlo_dag.tuners.strategy import Candidate, SearchStrategy
from arlo_dag.tuners.studies import open_study, optuna_log_level, storage_label
from arlo_dag.tuners.studies import tell as _tell
from arlo_dag.tuners.trials import TrialResult
from arlo_dag.units.hyperparameter import Categorical, HyperParameter, Integer, Real
from arlo_dag.units.input_loaders import InputLoader

__all__ = ["TunerOptuna", "OptunaStrategy", "SAMPLERS", "STRATEGIES", "OBJECTIVES"]

SAMPLERS = ("TPE", "CMA-ES", "RANDOM", "GRID")
STRATEGIES = ("sampler", "hyperband")
OBJECTIVES = ("mean", "iqm")  # what a trial is told and ranked by: the mean over its seeds, or the IQM
SAMPLER_FILE = "optuna_sampler.pkl"  # the sampler's state after the last ask, in the run directory


class OptunaStrategy(SearchStrategy):
    """Ask/tell on an Optuna study (see :mod:`arlo_dag.tuners.strategy`).

    Args:
        study (optuna.Study): the study asked and told.
        tuned (dict): ``{key: HyperParameter}`` of the tuned hyper-parameters.
        flat (dict): ``{key: flat name}`` (the study's parameter names).
        n_trials (int): finished trials (complete or failed) the study must reach.
        n_finished (int): finished trials already there.
        max_time_seconds (float): no trial is asked after this long.
        seeds (list[int]): the tuning seeds (a user attribute of each trial).
        logger (Logger): says when the time is up.
        run_dir (str, None): where the sampler's state is written after each ask (:data:`SAMPLER_FILE`;
            None: nowhere).
        objective (str, 'mean'): 'iqm' tells the study each trial's interquartile mean over its seeds instead
            of its mean.
    """

    def __init__(self, study: Any, tuned: dict[str, HyperParameter], flat: dict[str, str], n_trials: int,
                 n_finished: int, max_time_seconds: float, seeds: list[int], logger: Any,
                 run_dir: str | None = None, objective: str = "mean") -> None:
        self.study, self.tuned, self.flat, self.run_dir, self.objective = study, tuned, flat, run_dir, objective
        self.distributions = {flat[k]: hp.to_optuna_distribution() for k, hp in tuned.items()}
        self.n_trials, self.finished, self.asked = n_trials, n_finished, 0
        self.max_time_seconds, self.seeds, self.logger = max_time_seconds, list(seeds), logger
        self.start = time.perf_counter()
        self.expected_trials = n_trials
        self._said_time = False

    def _out_of_time(self) -> bool:
        out = time.perf_counter() - self.start >= self.max_time_seconds
        if out and not self._said_time:
            self._said_time = True
            self.logger.info(f"'max_time_seconds' ({self.max_time_seconds}) reached after {self.finished} trials.")
        return out

    def is_done(self) -> bool:
        """True once ``n_trials`` trials are finished or asked, or the time is up."""
        return self.finished + self.asked >= self.n_trials or self._out_of_time()

    def ask(self, n_free: int) -> list[Candidate]:
        """Up to ``n_free`` new trials of the study (the sampler's state is saved after the ask)."""
        out: list[Candidate] = []
        while len(out) < n_free and not self.is_done():
            trial = self.study.ask(fixed_distributions=self.distributions)
            trial.set_user_attr("seeds", self.seeds)
            hps = {k: hp.with_value(hp.value_from_optuna(trial.params[self.flat[k]])) for k, hp in self.tuned.items()}
            self.asked += 1
            out.append(Candidate(number=trial.number, hps=hps, handle=trial))
        if out and self.run_dir is not None:  # a resumed study continues the sampler from here
            save_pickle(self.run_dir, SAMPLER_FILE, {"n_trials": out[-1].number + 1, "sampler": self.study.sampler})
        return out

    def tell(self, candidate: Candidate, result: TrialResult) -> None:
        """Tell the study the trial's value (the mean or the IQM), or that it was pruned or failed."""
        from optuna.trial import TrialState

        trial = candidate.handle
        if result.status == "complete":
            trial.set_user_attr("eval_std", result.eval_std)
            trial.set_user_attr("per_seed_evals", list(result.evals))
            _tell(self.study, trial, iqm(result.evals) if self.objective == "iqm" else result.eval_mean)
        elif result.status == "pruned":  # the study holds its reports; Optuna keeps the last as its value
            trial.set_user_attr("pruned_step", result.pruned_step)
            _tell(self.study, trial, state=TrialState.PRUNED)
        else:
            trial.set_user_attr("error", result.error[:500])
            _tell(self.study, trial, state=TrialState.FAIL)
        self.asked -= 1
        self.finished += 1


class TunerOptuna(Tuner):
    """Tune with an Optuna sampler, asking one trial per free worker and telling each result when it is back.

    Args:
        block_to_opt (Block): a FeatureEngineering or ModelGeneration block, or an RLPipeline.
        eval_metric (Metric): ranks the trials (its ``direction`` is the study's).
        input_loader (InputLoader): makes each trial's ``train_data`` / ``env``.
        obj_name (str): the tuner's name (and its run directory's).
        seeder (int, 2), output_save_periodicity (int, 25), n_seeds (int, 1), n_holdout_seeds (int, 3),
            run_dir (str, None), create_heatmap (bool, None: True; alias create_explanatory_heatmap),
            progress (bool, True), storage (str or optuna storage, 'journal'): see :class:`Tuner`.
        **unit_args: the unit arguments by keyword (``log_mode``, ``checkpoint_log_path``, ``verbosity``,
            ``n_jobs``, ``job_type``): see :class:`Tuner`.
        sampler (str, 'TPE'): 'TPE', 'CMA-ES', 'RANDOM' or 'GRID'.  'CMA-ES' on a space with only
            categorical hyper-parameters warns and uses TPE.
        n_trials (int, 100): finished trials (complete, pruned or failed) the study must reach.
        max_time_seconds (int, 3600): no new trial is asked after this many seconds.
        grid_points (int, 5): values per Real (and wide Integer) hyper-parameter for 'GRID'.
        pruner (None, str or optuna.pruners.BasePruner, None): stop unpromising online trials from their
            epochs' evaluations (see :mod:`arlo_dag.tuners.pruning`): None / 'none' (no pruning),
            'median', 'halving', 'hyperband' or an Optuna pruner.  It is not part of the tuning problem: a
            resumed study may prune differently (its pruned rows stay pruned).
        strategy (str, 'sampler'): 'sampler' (``n_trials`` trials drawn by the sampler) or 'hyperband'
            (Hyperband's brackets over the tuned hyper-parameter that is a block's declared budget, whose
            promotions continue from the lower rung's budget points: :mod:`arlo_dag.tuners.hyperband`;
            ``n_trials`` is then the schedule's, and ``pruner`` must be None).
        eta (int, 3): hyperband's halving rate (>= 2).
        objective (str, 'mean'): what the study is told and the trials are ranked by: 'mean' (over the
            trial's seeds) or 'iqm' (their interquartile mean, :mod:`arlo_dag.tuners.spreads`; with
            ``n_seeds`` of 4 or more it drops the best and worst quarter of the seeds).

    Members:
        optuna_object_sampler (optuna.samplers.BaseSampler), opt_direction (str), study (optuna.Study),
        effective_sampler (str): the sampler used (after a CMA-ES fall-back).

    Raises:
        ArloValueError: any of :class:`Tuner`'s, an unknown sampler, strategy or objective, ``n_trials`` /
            ``max_time_seconds`` / ``grid_points`` < 1, an unknown pruner name, ``eta`` < 2, a pruner with
            'hyperband', or (at ``tune()``) a pruner with a storage object Dask workers cannot reach, or
            'hyperband' without a tuned budget.
        ArloTypeError: any of :class:`Tuner`'s, or a ``pruner`` that is neither a name nor an Optuna pruner.
    """

    # set when tune() starts the search (declared for the type checker): the trials asked before the kept
    # sampler state was written (None: not restored; -1 under 'hyperband')
    _sampler_covers: int | None
    _active_pruner: Any  # the Optuna pruner made at tune() (None: no pruning)
    _reporter_storage: Any  # the storage the trials' reporters open the study with

    def __init__(self, block_to_opt: Any, eval_metric: Metric, input_loader: InputLoader, obj_name: str,
                 seeder: int = 2, output_save_periodicity: int = 25, sampler: str = "TPE", n_trials: int = 100,
                 max_time_seconds: float = 3600, n_seeds: int = 1, n_holdout_seeds: int = 3,
                 run_dir: str | None = None, create_heatmap: bool | None = None, progress: bool = True,
                 storage: Any = "journal", grid_points: int = 5, create_explanatory_heatmap: bool | None = None,
                 pruner: Any = None, strategy: str = "sampler", eta: int = 3, objective: str = "mean",
                 **unit_args: Any) -> None:
        super().__init__(block_to_opt=block_to_opt, eval_metric=eval_metric, input_loader=input_loader,
                         obj_name=obj_name, seeder=seeder, output_save_periodicity=output_save_periodicity,
                         n_seeds=n_seeds, n_holdout_seeds=n_holdout_seeds, run_dir=run_dir,
                         create_heatmap=create_heatmap, progress=progress,
                         create_explanatory_heatmap=create_explanatory_heatmap, storage=storage, **unit_args)
        if sampler not in SAMPLERS:
            raise ArloValueError(f"TunerOptuna '{obj_name}': 'sampler' must be one of {SAMPLERS}, got {sampler!r}.")
        if strategy not in STRATEGIES:
            raise ArloValueError(f"TunerOptuna '{obj_name}': 'strategy' must be one of {STRATEGIES}, got {strategy!r}.")
        if strategy == "hyperband":
            brackets(1, 2, eta)  # eta checked now (an ArloValueError naming it)
            if pruner is not None:
                raise ArloValueError(f"TunerOptuna '{obj_name}': 'strategy=\"hyperband\"' schedules the budgets "
                                     "itself; leave 'pruner' None.")
        if objective not in OBJECTIVES:
            raise ArloValueError(f"TunerOptuna '{obj_name}': 'objective' must be one of {OBJECTIVES}, got "
                                 f"{objective!r}.")
        self.strategy, self.eta, self.objective = strategy, eta, objective
        for name, value in (("n_trials", n_trials), ("max_time_seconds", max_time_seconds),
                            ("grid_points", grid_points)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer)) or value < 1:
                raise ArloValueError(f"TunerOptuna '{obj_name}': '{name}' must be a positive number, got {value!r}.")
        self.sampler = sampler
        self.n_trials = int(n_trials)
        self.max_time_seconds = max_time_seconds
        self.grid_points = int(grid_points)
        if pruner is not None:
            make_pruner(pruner, f"TunerOptuna '{obj_name}'")  # checked now; made again at tune() (the CLI sets it)
        self.pruner = pruner
        self.pruner_label = pruner_name(pruner)
        self._active_pruner, self._reporter_storage = None, None
        self.opt_direction = eval_metric.direction
        self.optuna_object_sampler: Any = None
        self.effective_sampler: str | None = None
        self.study: Any = None  # the optuna.Study once tune() opened it

    # -- sampler ---------------------------------------------------------------------------------------------
    def _grid_space(self) -> dict[str, list[Any]]:
        space, flat = {}, self.flat_names()
        for key, hp in self.tuned_hyperparameters().items():
            if isinstance(hp, Categorical):
                space[flat[key]] = list(hp.to_optuna_distribution().choices)
            else:
                low, high = hp.range_of_values  # type: ignore[attr-defined]  # an Integer or a Real
                if isinstance(hp, Integer):
                    n = min(self.grid_points, int(high - low) + 1)
                    space[flat[key]] = sorted({int(v) for v in np.round(np.linspace(low, high, n))})
                elif isinstance(hp, Real) and hp.log:
                    space[flat[key]] = [float(v) for v in np.geomspace(low, high, self.grid_points)]
                else:
                    space[flat[key]] = [float(v) for v in np.linspace(low, high, self.grid_points)]
        return space

    def _make_sampler(self) -> Any:
        import optuna

        seed = int(self.seeder)
        name = self.sampler
        if name == "CMA-ES" and all(isinstance(hp, Categorical) for hp in self.tuned_hyperparameters().values()):
            self.logger.warning(f"TunerOptuna '{self.obj_name}': 'CMA-ES' does not work on categorical "
                                "hyper-parameters and every tuned one is categorical: using 'TPE' instead.")
            name = "TPE"
        self.effective_sampler = name
        if name == "TPE":
            return optuna.samplers.TPESampler(seed=seed, constant_liar=True)
        if name == "CMA-ES":
            return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False,
                                                independent_sampler=optuna.samplers.TPESampler(seed=seed))
        if name == "RANDOM":
            return optuna.samplers.RandomSampler(seed=seed)
        space = self._grid_space()
        size = int(np.prod([len(v) for v in space.values()]))
        if size < self.n_trials:
            self.logger.info(f"TunerOptuna '{self.obj_name}': the grid has {size} points: 'n_trials' becomes {size}.")
            self.n_trials = size
        return optuna.samplers.GridSampler(space, seed=seed)

    # -- the problem ----------------------------------------------------------------------------------------
    def _sampler_settings(self) -> dict[str, Any]:
        settings: dict[str, Any] = {"tuner": type(self).__name__, "sampler": self.sampler}
        if self.sampler == "GRID":
            settings["grid_points"] = self.grid_points
        if self.strategy != "sampler":
            settings.update(strategy=self.strategy, eta=self.eta)
        if self.objective != "mean":
            settings["objective"] = self.objective
        return settings

    def _extra_problem_parts(self) -> dict[str, tuple[Any, Any]]:
        # where the study lives: the trial table of a run directory belongs to one study in one storage
        label = storage_label(self.storage)
        return {"storage": (label, label)}

    # -- the search ------------------------------------------------------------------------------------------
    def _make_strategy(self) -> SearchStrategy:
        import optuna
        from optuna.trial import TrialState

        optuna.logging.set_verbosity(optuna_log_level(self.verbosity))
        self.optuna_object_sampler = self._make_sampler()
        self.study = open_study(self.study_name, self.storage, self.run_dir, self.opt_direction,
                                self.eval_metric.obj_name, sampler=self.optuna_object_sampler)
        hyperband = self.strategy == "hyperband"
        if hyperband and self.pruner is not None:  # set after construction (the CLI's flags)
            raise ArloValueError(f"TunerOptuna '{self.obj_name}': 'strategy=\"hyperband\"' schedules the budgets "
                                 "itself; leave 'pruner' None.")
        if hyperband:  # its schedule runs again from the start (module arlo_dag.tuners.hyperband)
            self._sampler_covers = -1  # no interrupted trial is enqueued: the schedule asks what it needs
        else:
            self._restore_sampler()
        self._recover_interrupted(TrialState)
        self._active_pruner = make_pruner(self.pruner, f"TunerOptuna '{self.obj_name}'")
        self.pruner_label = pruner_name(self.pruner)
        if self._active_pruner is not None:
            self._reporter_storage = reporter_storage(self.storage, self.run_dir,
                                                     self.trial_pool is None or not self.trial_pool.is_dask)
        if hyperband:
            tuned, flat = self.tuned_hyperparameters(), self.flat_names()
            key = budget_key(self.block_to_opt, tuned, flat)
            if key is None:
                raise ArloValueError(f"TunerOptuna '{self.obj_name}': 'strategy=\"hyperband\"' needs a tuned "
                                     "hyper-parameter that is a block's declared budget (budget_params: FQI's "
                                     "n_iterations, an online block's n_epochs), with a range_of_values.")
            strategy = HyperbandStrategy(self.study, tuned, flat, key, self.eta, self.seeds, self.opt_direction,
                                         self.logger)
            self.logger.info(f"hyperband over {flat[key]}: {len(strategy.schedule)} brackets, "
                             f"{strategy.expected_trials} evaluations.")
            return strategy
        finished = self._n_finished(TrialState)
        if finished:
            self.logger.info(f"resuming study '{self.study_name}': {finished} of {self.n_trials} trials already done.")
        return OptunaStrategy(self.study, self.tuned_hyperparameters(), self.flat_names(), self.n_trials, finished,
                              self.max_time_seconds, self.seeds, self.logger, run_dir=self.run_dir,
                              objective=self.objective)

    def _restore_sampler(self) -> None:
        """A study that has trials already (a resumed run) goes on with the sampler as the last ask left it
        (:data:`SAMPLER_FILE`), when that is a sampler of the same class; else with the new one.  Sets
        ``_sampler_covers``: the trials asked before that state was written (None: not restored)."""
        self._sampler_covers = None
        path = os.path.join(self.run_dir, SAMPLER_FILE)
        if not self.study.get_trials(deepcopy=False) or not os.path.exists(path):
            return
        try:
            with open(path, "rb") as fh:
                kept = pickle.load(fh)  # the run directory's own file, written by save_pickle after an ask
        except Exception as exc:  # noqa: BLE001 - an unreadable state costs the replayed draws, not the run
            self.logger.warning(f"the sampler's state {path} could not be read ({exc}): a new sampler goes on.")
            return
        if not isinstance(kept, dict) or type(kept.get("sampler")) is not type(self.optuna_object_sampler):
            return
        self.study.sampler = self.optuna_object_sampler = kept["sampler"]
        self._sampler_covers = int(kept["n_trials"])
        self.logger.info("resuming with the sampler's state after its last ask.")

    def epoch_reporter(self, candidate: Candidate) -> EpochReporter | None:
        """The :class:`~arlo_dag.tuners.pruning.EpochReporter` of ``candidate``'s trial (None without a pruner
        or for a candidate the study did not ask)."""
        import optuna

        if self._active_pruner is None or not isinstance(candidate.handle, optuna.trial.Trial):
            return None
        return EpochReporter(self.study_name, self._reporter_storage, self.run_dir, candidate.handle._trial_id,
                             candidate.number, self._active_pruner)

    def _on_row(self, row: dict[str, Any], candidate: Candidate) -> None:
        import optuna

        # a repeat of an earlier configuration says so in the study too (before it is told: it still runs)
        if row["duplicate_of"] is not None and isinstance(candidate.handle, optuna.trial.Trial):
            candidate.handle.set_user_attr("duplicate_of", int(row["duplicate_of"]))

    def _n_finished(self, TrialState: Any) -> int:
        interrupted = set(self.study.user_attrs.get("arlo_interrupted_trials", []))
        return sum(1 for t in self.study.get_trials(deepcopy=False)
                   if t.state in (TrialState.COMPLETE, TrialState.PRUNED)
                   or (t.state == TrialState.FAIL and t.number not in interrupted))

    def _recover_interrupted(self, TrialState: Any) -> None:
        """Trials left RUNNING by a killed driver: one whose result reached the trial table is told it;
        the others are failed, listed in the study's user attribute ``arlo_interrupted_trials`` (they do
        not count towards ``n_trials``) and their params are asked again."""
        interrupted = set(self.study.user_attrs.get("arlo_interrupted_trials", []))
        for t in self.study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            row = self.ledger.row(t.number)
            if row is not None:  # killed after the table got the result but before the study did
                if row["status"] == "complete":
                    _tell(self.study, t.number, row["eval_mean"])
                elif row["status"] == "pruned":
                    _tell(self.study, t.number, state=TrialState.PRUNED)
                else:
                    _tell(self.study, t.number, state=TrialState.FAIL)
                self.logger.info(f"trial {t.number} had finished before the interruption: its result is kept.")
                continue
            interrupted.add(t.number)
            self.study.set_user_attr("arlo_interrupted_trials", sorted(interrupted))
            self.study.tell(t.number, state=TrialState.FAIL)
            if self._sampler_covers is not None and t.number >= self._sampler_covers:
                # asked after the kept sampler state was written: the sampler draws it again, in its turn
                self.logger.info(f"trial {t.number} was interrupted: the sampler proposes it again.")
                continue
            if t.params:
                self.study.enqueue_trial(t.params, skip_if_exists=False)
            self.logger.info(f"trial {t.number} was interrupted: it is asked again.")
