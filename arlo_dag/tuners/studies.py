"""Optuna studies of both tuners: storage, naming, the objective's name, and the genetic tuner's record.

Storage (the ``storage`` argument of both tuners):

- ``'journal'`` (default): ``optuna_journal.log`` in the run directory, a
  :class:`~optuna.storages.JournalStorage` on a :class:`~optuna.storages.journal.JournalFileBackend`
  with an open-lock (it works on network file systems; any number of processes may share it), whose
  appends are not fsynced (:class:`UnsyncedJournalFileBackend`: Optuna's fsync of each of the ~7 records
  a trial writes cost ~30 ms of the driver per trial; a killed process loses nothing, since what it
  wrote is in the kernel's page cache, as for ``trials.jsonl``; only a crash of the machine itself may
  lose the last records, and resume then re-runs those trials). For an fsync per record, pass
  ``optuna.storages.JournalStorage(JournalFileBackend(path))`` or use ``'sqlite'``;
- ``'sqlite'``: ``optuna.db`` in the run directory, opened with a 60 s busy timeout
  (:data:`SQLITE_TIMEOUT_S`) so that concurrent writers wait instead of failing with "database is locked";
- any other string: an Optuna storage URL (``sqlite:///...`` also gets the timeout); or an Optuna
  storage object, used as it is.

Only the driver (the process that calls ``tune()``) talks to the storage: Dask workers run trials and
return results, so the storage sees one writer per tuning however many workers there are.

A study is named ``<obj_name>-<problem fingerprint[:12]>`` (a changed problem never resumes an old
study) and its objective after the tuner's metric (``study.set_metric_names([metric.obj_name])``).
The genetic tuner's trials go to such a study too (:class:`StudyRecord`), each as a finished trial
with the user attributes ``arlo_trial``, ``generation``, ``agent`` (and ``duplicate_of``), so that
``optuna-dashboard <run_dir>/optuna_journal.log`` shows either tuner.
"""

import json
import os
import warnings
from typing import Any

from arlo_dag.tuners.identity import mask_url
from arlo_dag.units.hyperparameter import Categorical, HyperParameter

__all__ = ["tell", "optuna_log_level", "make_storage", "storage_label", "free_study_name", "open_study", "to_optuna_value", "StudyRecord",
           "SQLITE_TIMEOUT_S", "STORAGES", "UnsyncedJournalFileBackend"]

SQLITE_TIMEOUT_S = 60
STORAGES = ("journal", "sqlite")


def optuna_log_level(verbosity: int) -> int:
    """Optuna's logging level for a tuner's ``verbosity``: errors only at 0, warnings up to 3, infos at 4."""
    import optuna

    if verbosity <= 0:
        return optuna.logging.ERROR
    return optuna.logging.WARNING if verbosity < 4 else optuna.logging.INFO


class UnsyncedJournalFileBackend:
    """Optuna's journal file backend (``JournalFileBackend`` with a ``JournalFileOpenLock``: the same file,
    format and lock, readable by Optuna and optuna-dashboard) whose appends skip the ``fsync``.

    Args:
        path (str): the journal file (created when missing).
        grace_period (int, 30): seconds after which a lock that was never released is broken.
    """

    def __init__(self, path: str, grace_period: int = 30) -> None:
        from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock

        self.path = path
        self._lock = JournalFileOpenLock(path, grace_period=grace_period)
        self._file = JournalFileBackend(path, lock_obj=self._lock)

    def read_logs(self, log_number_from: int) -> Any:
        """The records from number ``log_number_from`` on (Optuna's reader)."""
        return self._file.read_logs(log_number_from)

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        """Append ``logs`` under the lock, as one write, without fsync."""
        text = "".join(json.dumps(log, separators=(",", ":")) + "\n" for log in logs)
        self._lock.acquire()
        try:
            with open(self.path, "ab") as fh:
                fh.write(text.encode("utf-8"))
        finally:
            self._lock.release()


def make_storage(storage: Any, run_dir: str) -> Any:
    """The Optuna storage for the ``storage`` argument (see the module docstring).

    Args:
        storage (str or optuna storage): 'journal', 'sqlite', a storage URL or a storage object (returned as is).
        run_dir (str): where 'journal' and 'sqlite' keep their file.
    """
    from optuna.storages import JournalStorage, RDBStorage

    if storage == "journal":
        return JournalStorage(UnsyncedJournalFileBackend(os.path.join(run_dir, "optuna_journal.log")))
    if storage == "sqlite":
        storage = f"sqlite:///{os.path.abspath(os.path.join(run_dir, 'optuna.db'))}"
    if isinstance(storage, str) and storage.startswith("sqlite:"):
        return RDBStorage(storage, engine_kwargs={"connect_args": {"timeout": SQLITE_TIMEOUT_S}})
    return storage


def storage_label(storage: Any) -> str:
    """A readable, password-free name of the ``storage`` argument (part of the Optuna problem)."""
    if not isinstance(storage, str):  # an Optuna storage object: its URL (RDB) or its class
        from optuna.storages import RDBStorage

        return mask_url(storage.url) if isinstance(storage, RDBStorage) else f"<{type(storage).__name__}>"
    return storage if storage in STORAGES else mask_url(storage)


def free_study_name(name: str, storage: Any, run_dir: str, logger: Any, owner: str) -> str:
    """``name``, or ``name-2``, ``name-3``... when a user-given storage already holds a study of that name
    (one without this run directory's table is not resumed).

    Args:
        name (str): the wanted name; storage, run_dir: as :func:`make_storage` takes them.
        logger (Logger): told about a renaming or an unreachable storage (which is not an error here).
        owner (str): the tuner's name, in messages.
    """
    if storage in STORAGES:
        return name  # the storage lives in the (new) run directory
    import optuna

    try:
        taken = set(optuna.get_all_study_names(storage=make_storage(storage, run_dir)))
    except Exception as exc:  # an unreachable storage fails again, with Optuna's message, when the study opens
        logger.warning(f"Tuner '{owner}': could not list the studies of the storage: {exc}")
        return name
    candidate, k = name, 2
    while candidate in taken:
        candidate, k = f"{name}-{k}", k + 1
    if candidate != name:
        logger.info(f"Tuner '{owner}': the storage already holds a study '{name}' with no run directory of its own: "
                    f"the new study is '{candidate}'.")
    return candidate


def open_study(name: str | None, storage: Any, run_dir: str, direction: str, metric_name: str, sampler: Any = None) -> Any:
    """Create or load the study ``name`` and name its objective ``metric_name``.

    Args:
        name (str, None): the study (None: a name Optuna makes up); storage, run_dir: as
            :func:`make_storage` takes them.
        direction (str): 'maximize' or 'minimize'.
        metric_name (str): the objective's name.
        sampler (optuna.samplers.BaseSampler, None): the study's sampler (None: Optuna's default).

    Returns:
        optuna.Study: the study.
    """
    import optuna

    study = optuna.create_study(study_name=name, storage=make_storage(storage, run_dir), sampler=sampler,
                                direction=direction, load_if_exists=True)
    if study.metric_names != [metric_name]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            study.set_metric_names([metric_name])
    return study


def to_optuna_value(hp: HyperParameter) -> Any:
    """The value of ``hp`` as its :meth:`to_optuna_distribution` holds it (a non-plain categorical: its index)."""
    value = hp.current_actual_value
    if isinstance(hp, Categorical):
        choices = hp.to_optuna_distribution().choices
        index = hp.index_of(value, same_type=True)
        return choices[index]
    return value


class StudyRecord:
    """The genetic tuner's trials in an Optuna study (for optuna-dashboard; the search does not read it).

    Args:
        study (optuna.Study): from :func:`open_study`.
        flat (dict): ``{key: flat name}``: the study's parameter names are the table's flat names.
    """

    def __init__(self, study: Any, flat: dict[str, str]) -> None:
        self.study = study
        self.flat = dict(flat)
        self.recorded = {t.user_attrs.get("arlo_trial") for t in study.get_trials(deepcopy=False)}

    def record(self, row: dict[str, Any], hps: dict[str, HyperParameter]) -> None:
        """Add the table row ``row`` (its tuned hyper-parameters ``hps``) unless it is already there."""
        import optuna
        from optuna.trial import TrialState

        if row["trial"] in self.recorded:
            return
        complete = row["status"] == "complete"
        attrs: dict[str, Any] = {"arlo_trial": int(row["trial"]), "eval_std": row.get("eval_std"),
                 "per_seed_evals": list(row.get("per_seed_evals") or []), "seeds": list(row.get("seeds") or [])}
        for col in ("generation", "agent", "duplicate_of"):
            if row.get(col) is not None:
                attrs[col] = int(row[col])
        if not complete:
            attrs["error"] = str(row.get("error") or "")[:500]
        params = {self.flat.get(k, k): to_optuna_value(hp) for k, hp in hps.items()}
        dists = {self.flat.get(k, k): hp.to_optuna_distribution() for k, hp in hps.items()}
        trial = optuna.trial.create_trial(state=TrialState.COMPLETE if complete else TrialState.FAIL,
                                          value=float(row["eval_mean"]) if complete else None, params=params,
                                          distributions=dists, user_attrs=attrs)
        self.study.add_trial(trial)
        self.recorded.add(row["trial"])

    def restart(self, storage: Any, run_dir: str, direction: str, metric_name: str) -> None:
        """Delete the study and open it empty (the table was cut: the record must not keep dropped trials)."""
        import optuna

        name = self.study.study_name
        optuna.delete_study(study_name=name, storage=make_storage(storage, run_dir))
        self.study = open_study(name, storage, run_dir, direction, metric_name)
        self.recorded = set()


def tell(study: Any, trial: Any, *args: Any, **kwargs: Any) -> None:
    """``study.tell``; Optuna's GridSampler calls ``study.stop()`` once the grid is covered, which outside
    ``optimize()`` raises after the result is stored (in a ``finally``): that is the end of the grid.

    Raises:
        RuntimeError: any other error of ``study.tell``.
    """
    try:
        study.tell(trial, *args, **kwargs)
    except RuntimeError as exc:
        if "Study.stop" not in str(exc):
            raise
