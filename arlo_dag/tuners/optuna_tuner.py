""":class:`TunerOptuna` (§26): Optuna's samplers over the executor, with ask/tell and a resumable study.

The driver keeps as many trials in flight as the executor has workers: it asks Optuna for a trial
whenever a worker is free and tells it the result as soon as it is back (TPE uses
``constant_liar`` so that trials asked together differ).  The study lives in the run directory
(a journal file by default, or SQLite), which ``optuna-dashboard`` opens; running the same command
again loads it and goes on until ``n_trials`` trials have finished.  The study is named
``<obj_name>-<problem fingerprint[:12]>`` (see :mod:`arlo_dag.tuners.identity`), so a changed problem
never resumes an old study, not even in a storage URL shared by many tunings.  A trial left
running by a killed driver is marked failed (listed in the study's user attribute
``arlo_interrupted_trials``, and not counted) and its params are asked again, so its finished
stages are cache hits.
"""

import os
import time

import numpy as np

from arlo_dag.core.errors import ArloValueError
from arlo_dag.tuners.base import Tuner
from arlo_dag.tuners.identity import mask_url
from arlo_dag.units.hyperparameter import Categorical, Integer

__all__ = ["TunerOptuna", "SAMPLERS"]

SAMPLERS = ("TPE", "CMA-ES", "RANDOM", "GRID")


class TunerOptuna(Tuner):
    """Tune with an Optuna sampler (§26.1).

    Args:
        block_to_opt, eval_metric, input_loader, obj_name, output_save_periodicity, n_seeds,
        n_holdout_seeds, run_dir, create_heatmap (alias create_explanatory_heatmap), progress, n_jobs,
        job_type: see :class:`Tuner`.
        sampler (str, 'TPE'): 'TPE', 'CMA-ES', 'RANDOM' or 'GRID'.  'CMA-ES' on a space with only
            categorical hyper-parameters warns and uses TPE.
        n_trials (int, 100): finished trials (complete or failed) the study must reach.
        max_time_seconds (int, 3600): no new trial is asked after this many seconds.
        storage (str, 'journal'): 'journal' (``optuna_journal.log`` in the run directory), 'sqlite'
            (``optuna.db`` there), or any Optuna storage URL.
        grid_points (int, 5): values per Real (and wide Integer) hyper-parameter for 'GRID'.

    Members:
        optuna_object_sampler (optuna.samplers.BaseSampler), opt_direction (str), study (optuna.Study).

    Raises:
        ArloValueError: an unknown sampler, ``n_trials`` / ``max_time_seconds`` / ``grid_points`` < 1.
    """

    def __init__(self, block_to_opt, eval_metric, input_loader, obj_name, seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process", output_save_periodicity=25,
                 sampler="TPE", n_trials=100, max_time_seconds=3600, n_seeds=1, n_holdout_seeds=3, run_dir=None,
                 create_heatmap=None, progress=True, storage="journal", grid_points=5,
                 create_explanatory_heatmap=None):
        super().__init__(block_to_opt=block_to_opt, eval_metric=eval_metric, input_loader=input_loader,
                         obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type, output_save_periodicity=output_save_periodicity, n_seeds=n_seeds,
                         n_holdout_seeds=n_holdout_seeds, run_dir=run_dir, create_heatmap=create_heatmap,
                         progress=progress, create_explanatory_heatmap=create_explanatory_heatmap)
        if sampler not in SAMPLERS:
            raise ArloValueError(f"TunerOptuna '{obj_name}': 'sampler' must be one of {SAMPLERS}, got {sampler!r}.")
        for name, value in (("n_trials", n_trials), ("max_time_seconds", max_time_seconds),
                            ("grid_points", grid_points)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer)) or value < 1:
                raise ArloValueError(f"TunerOptuna '{obj_name}': '{name}' must be a positive number, got {value!r}.")
        self.sampler = sampler
        self.n_trials = int(n_trials)
        self.max_time_seconds = max_time_seconds
        self.storage = storage
        self.grid_points = int(grid_points)
        self.opt_direction = eval_metric.direction
        self.optuna_object_sampler = None
        self.study = None

    # -- sampler and storage ---------------------------------------------------------------------------------
    def _distributions(self):
        return {k: hp.to_optuna_distribution() for k, hp in self.tuned_hyperparameters().items()}

    def _grid_space(self):
        space = {}
        for key, hp in self.tuned_hyperparameters().items():
            if isinstance(hp, Categorical):
                space[key] = list(hp.to_optuna_distribution().choices)
            else:
                low, high = hp.range_of_values
                if isinstance(hp, Integer):
                    n = min(self.grid_points, int(high - low) + 1)
                    space[key] = sorted({int(v) for v in np.round(np.linspace(low, high, n))})
                elif getattr(hp, "log", False):
                    space[key] = [float(v) for v in np.geomspace(low, high, self.grid_points)]
                else:
                    space[key] = [float(v) for v in np.linspace(low, high, self.grid_points)]
        return space

    def _make_sampler(self):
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

    def _make_storage(self):
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock

        if self.storage == "journal":
            path = os.path.join(self.run_dir, "optuna_journal.log")
            return JournalStorage(JournalFileBackend(path, lock_obj=JournalFileOpenLock(path, grace_period=30)))
        if self.storage == "sqlite":
            return f"sqlite:///{os.path.abspath(os.path.join(self.run_dir, 'optuna.db'))}"
        return self.storage

    # -- the problem ----------------------------------------------------------------------------------------
    def _sampler_settings(self):
        settings = {"tuner": type(self).__name__, "sampler": self.sampler}
        if self.sampler == "GRID":
            settings["grid_points"] = self.grid_points
        return settings

    def _storage_label(self):
        if not isinstance(self.storage, str):  # an optuna storage object
            url = getattr(self.storage, "url", None)
            return mask_url(url) if isinstance(url, str) else f"<{type(self.storage).__name__}>"
        return self.storage if self.storage in ("journal", "sqlite") else mask_url(self.storage)

    def _extra_problem_parts(self):
        # where the study lives: the trial table of a run directory belongs to one study in one storage
        label = self._storage_label()
        return {"storage": (label, label)}

    def _problem_extras(self, old):
        if old is not None and old.get("study_name"):
            self.study_name = old["study_name"]
        else:
            self.study_name = self._free_study_name(f"{self.obj_name}-{self.problem_fingerprint[:12]}")
        return {"study_name": self.study_name}

    def _free_study_name(self, name):
        """``name``, or ``name-2``, ``name-3``... when a user-given storage already holds a study of that name
        (without this run directory's table, it is not resumed)."""
        if self.storage in ("journal", "sqlite"):
            return name  # the storage lives in the (new) run directory
        import optuna

        try:
            taken = set(optuna.get_all_study_names(storage=self._make_storage()))
        except Exception as exc:  # an unreachable storage fails again, with Optuna's message, in _search
            self.logger.warning(f"TunerOptuna '{self.obj_name}': could not list the studies of the storage: {exc}")
            return name
        candidate, k = name, 2
        while candidate in taken:
            candidate, k = f"{name}-{k}", k + 1
        if candidate != name:
            self.logger.info(f"TunerOptuna '{self.obj_name}': the storage already holds a study '{name}' with no run "
                             f"directory of its own: the new study is '{candidate}'.")
        return candidate

    def _expected_trials(self):
        return self.n_trials

    # -- the search ------------------------------------------------------------------------------------------
    def _search(self):
        import optuna
        from optuna.trial import TrialState

        optuna.logging.set_verbosity(optuna.logging.WARNING if self.verbosity < 4 else optuna.logging.INFO)
        self.optuna_object_sampler = self._make_sampler()
        self.study = optuna.create_study(study_name=self.study_name, storage=self._make_storage(),
                                         sampler=self.optuna_object_sampler, direction=self.opt_direction,
                                         load_if_exists=True)
        self._recover_interrupted(TrialState)
        distributions = self._distributions()
        tuned = self.tuned_hyperparameters()
        finished = self._n_finished(TrialState)
        if finished:
            self.logger.info(f"resuming study '{self.study_name}': {finished} of {self.n_trials} trials already done.")
        asked = {}
        start = time.perf_counter()
        while True:
            while (len(self._pool) < self._pool.n_slots and finished + len(self._pool) < self.n_trials
                   and time.perf_counter() - start < self.max_time_seconds):
                trial = self.study.ask(fixed_distributions=distributions)
                trial.set_user_attr("seeds", list(self.seeds))
                hps = {k: hp.with_value(hp.value_from_optuna(trial.params[k])) for k, hp in tuned.items()}
                asked[trial.number] = trial
                self._launch(trial.number, hps)
            if len(self._pool) == 0:
                break
            number, res = self._collect()
            trial = asked.pop(number)
            if res.status == "complete":
                trial.set_user_attr("eval_std", res.eval_std)
                trial.set_user_attr("per_seed_evals", res.evals)
                self._tell(trial, res.eval_mean)
            else:
                trial.set_user_attr("error", res.error[:500])
                self._tell(trial, state=TrialState.FAIL)
            finished += 1
        if finished < self.n_trials:
            self.logger.info(f"'max_time_seconds' ({self.max_time_seconds}) reached after {finished} trials.")

    def _tell(self, trial, *args, **kwargs):
        """``study.tell``; Optuna's GridSampler calls ``study.stop()`` once the grid is covered, which outside
        ``optimize()`` raises after the result is stored (in a ``finally``): that is the end of the grid."""
        try:
            self.study.tell(trial, *args, **kwargs)
        except RuntimeError as exc:
            if "Study.stop" not in str(exc):
                raise

    def _n_finished(self, TrialState):
        interrupted = set(self.study.user_attrs.get("arlo_interrupted_trials", []))
        return sum(1 for t in self.study.get_trials(deepcopy=False)
                   if t.state in (TrialState.COMPLETE, TrialState.PRUNED)
                   or (t.state == TrialState.FAIL and t.number not in interrupted))

    def _recover_interrupted(self, TrialState):
        """Trials left RUNNING by a killed driver: one whose result reached the trial table is told it;
        the others are failed, listed in the study's user attribute ``arlo_interrupted_trials`` (they do
        not count towards ``n_trials``) and their params are asked again."""
        interrupted = set(self.study.user_attrs.get("arlo_interrupted_trials", []))
        rows = {row["trial"]: row for row in self.trial_rows}
        for t in self.study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            row = rows.get(t.number)
            if row is not None:  # killed after the table got the result but before the study did
                if row["status"] == "complete":
                    self._tell(t.number, row["eval_mean"])
                else:
                    self._tell(t.number, state=TrialState.FAIL)
                self.logger.info(f"trial {t.number} had finished before the interruption: its result is kept.")
                continue
            interrupted.add(t.number)
            self.study.set_user_attr("arlo_interrupted_trials", sorted(interrupted))
            self.study.tell(t.number, state=TrialState.FAIL)
            if t.params:
                self.study.enqueue_trial(t.params, skip_if_exists=False)
            self.logger.info(f"trial {t.number} was interrupted: it is asked again.")
