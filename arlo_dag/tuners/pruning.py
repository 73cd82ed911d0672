"""Pruning: a trial reports each epoch's (or FQI iteration's) evaluation and an Optuna pruner may stop it.

The reporter is a run-time companion of a trial, like a progress bar: it is **no part of any cache
key** and never changes what a stage computes (the training stage's key covers the few lines of
:func:`report_epoch`, as it covers any code a stage calls, never the reporter it finds installed).

- :class:`TunerOptuna` with a ``pruner`` gives each trial an :class:`EpochReporter` (picklable: the
  study's name, a storage the workers can reach, the trial's id, the pruner);
- :func:`~arlo_dag.tuners.trials.run_trial`, on the Dask worker, installs it for the trial
  (:func:`reporting`, for the thread that runs the trial: its stages run there);
- the online training loop (``stages/online/loop.py``) calls :func:`report_epoch` after each epoch,
  once that epoch's state has been offered as a budget point, and FQI / DoubleFQI after each iteration
  (``stages/offline/fqi.py``: the iteration is the step).  With no reporter installed
  (a plain ``learn()``, the genetic tuner, the held-out re-evaluation) it does nothing;
- the reporter evaluates the epoch's policy with the trial's metric (a fresh copy, seeded as the
  trial's final evaluation: the value at the last epoch is the trial's own evaluation), with numpy's,
  Python's and torch's global generators saved and set back around it and on a copy of the policy, so
  the training goes on exactly as without it; then, Optuna's distributed pattern, it opens the study
  from the storage on the worker (``optuna.load_study``, once per trial), reports
  ``trial.report(value, step)`` and asks ``trial.should_prune()``; True raises ``optuna.TrialPruned``.

**Steps.**  Seeds of a trial train one after another; seed ``k``'s epoch ``e`` of a block trained for
``n_epochs`` is step ``k * n_epochs + e`` (the epochs the trial has trained so far; with one seed the
step is the epoch, 1 for the first).  The trial's very last epoch is reported but never pruned: its
work is done, and stopping it there would only throw the finished training away.  A training
continued from a stored budget point (see :mod:`arlo_dag.engine.continuation`) reports the epochs it takes
from the store first (their policies are in the point), then its new ones; a training that is a cache hit reports nothing (it is
never pruned).  A metric that cannot score one policy (a :class:`~arlo_dag.SomeSpecificMetric`, the rolling
time-series one) or an evaluation that fails or is not finite reports nothing for that epoch.

**What a pruned trial leaves.**  The stage raising ``TrialPruned`` stores no output (so no entry
claims to be its full result); the epochs it finished were offered as budget points before the
report, so they stay in the store: a later trial of the same family (the same hyper-parameters but
``n_epochs``) with at least as many epochs continues from the last one instead of from scratch.  The
trial comes back with ``status='pruned'``, ``pruned_step`` and, as ``eval_mean``, its last reported
value (what Optuna records as the value of a pruned trial); it is never the best trial.

**Storage.**  The workers report through the tuner's storage: the run directory's journal file (or
SQLite file, or an RDB URL) reachable from every worker, which on one machine a file path is.  An
Optuna storage object other than an RDB one is usable only when trials run in the driver's process.
"""

import contextlib
import copy
import math
import os
import random
import sys
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.session import current_session

__all__ = ["EpochReporter", "report_epoch", "reporting", "is_pruned", "make_pruner", "pruner_name",
           "reporter_storage", "PRUNER_NAMES"]

PRUNER_NAMES = ("none", "median", "halving", "hyperband")

# {thread id: EpochReporter}: run-time state (a MemoDict: the cache keys' walk skips its contents, so the
# training stage's key holds report_epoch's few lines of code and never a reporter)
_ACTIVE = current_session().memo("tuners.pruning.active", kind="state")


def make_pruner(pruner: Any, owner: str = "TunerOptuna") -> Any:
    """The Optuna pruner for the ``pruner`` argument of :class:`TunerOptuna`, or None for no pruning.

    Args:
        pruner (None, str or optuna.pruners.BasePruner): None or 'none': no pruning; 'median'
            (``MedianPruner(n_startup_trials=5)``), 'halving' (``SuccessiveHalvingPruner()``),
            'hyperband' (``HyperbandPruner()``); a pruner object is used as it is (``NopPruner``: none).
        owner (str, 'TunerOptuna'): named in the error.

    Returns:
        optuna.pruners.BasePruner or None: the pruner.

    Raises:
        ArloValueError: an unknown name; ArloTypeError: neither a name nor an Optuna pruner.
    """
    if pruner is None or pruner == "none":
        return None
    import optuna

    if isinstance(pruner, str):
        makers = {"median": optuna.pruners.MedianPruner, "halving": optuna.pruners.SuccessiveHalvingPruner,
                  "hyperband": optuna.pruners.HyperbandPruner}
        if pruner not in makers:
            raise ArloValueError(f"{owner}: 'pruner' must be one of {PRUNER_NAMES} or an Optuna pruner, got "
                                 f"{pruner!r}.")
        return makers[pruner]()
    if not isinstance(pruner, optuna.pruners.BasePruner):
        raise ArloTypeError(f"{owner}: 'pruner' must be None, one of {PRUNER_NAMES} or an optuna.pruners.BasePruner, "
                            f"got {type(pruner).__name__}.")
    return None if isinstance(pruner, optuna.pruners.NopPruner) else pruner


def pruner_name(pruner: Any) -> str:
    """A readable name of a pruner argument ('none' for no pruning)."""
    if pruner is None or isinstance(pruner, str):
        return pruner or "none"
    return type(pruner).__name__


def reporter_storage(storage: Any, run_dir: str, in_process: bool) -> Any:
    """What an :class:`EpochReporter` opens the study with: ``storage`` itself when it is a name or URL
    (opened on the worker with :func:`arlo_dag.tuners.studies.make_storage`), an RDB storage's URL, or,
    for trials run in this process, the storage object.

    Raises:
        ArloValueError: another Optuna storage object with trials on other processes (the workers could
            not reach it).
    """
    if isinstance(storage, str):
        return storage
    from optuna.storages import RDBStorage

    if isinstance(storage, RDBStorage):
        return storage.url
    if in_process:
        return storage
    raise ArloValueError(f"pruning on Dask workers needs a storage they can reach: 'journal', 'sqlite' or a storage "
                         f"URL, not a {type(storage).__name__} object.")


def is_pruned(exc: BaseException | None) -> bool:
    """True when ``exc`` (or an exception it was raised from) is ``optuna.TrialPruned``."""
    optuna = sys.modules.get("optuna")
    if optuna is None:
        return False
    seen = 0
    while exc is not None and seen < 10:
        if isinstance(exc, optuna.TrialPruned):
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


@contextlib.contextmanager
def reporting(reporter: "EpochReporter | None") -> Iterator["EpochReporter | None"]:
    """Install ``reporter`` (an :class:`EpochReporter` or None) for the code this thread runs inside the block
    (stages run in the thread that calls ``learn()``)."""
    ident = threading.get_ident()
    previous = _ACTIVE.pop(ident, None)
    if reporter is not None:
        _ACTIVE[ident] = reporter
    try:
        yield reporter
    finally:
        _ACTIVE.pop(ident, None)
        if previous is not None:
            _ACTIVE[ident] = previous


def report_epoch(epoch: int, policy: Any, env: Any, n_epochs: int | None = None) -> None:
    """The training loop's hook, called after each epoch: report the policy to the trial's reporter
    (none installed: nothing happens).

    Args:
        epoch (int): epochs completed (1 after the first).
        policy (BasePolicy): the policy at that point (not modified).
        env (EnvSpec): the environment the block trains on (the policy is evaluated on it).
        n_epochs (int, None): the block's ``n_epochs`` (the step of seed ``k`` is ``k * n_epochs + epoch``).

    Raises:
        optuna.TrialPruned: the pruner stops the trial.
    """
    reporter = _ACTIVE.get(threading.get_ident())
    if reporter is not None:
        reporter.report(epoch, policy, env, n_epochs)


def _global_rng_states() -> tuple[Any, Any, Any]:
    torch = sys.modules.get("torch")
    return (np.random.get_state(), random.getstate(), None if torch is None else torch.get_rng_state())


def _set_global_rng_states(states: tuple[Any, Any, Any]) -> None:
    np.random.set_state(states[0])
    random.setstate(states[1])
    if states[2] is not None:
        sys.modules["torch"].set_rng_state(states[2])


class EpochReporter:
    """Reports a trial's epochs to its Optuna study and raises ``optuna.TrialPruned`` when told to.

    Args:
        study_name (str): the study; storage: what :func:`reporter_storage` gave; run_dir (str): the run
            directory ('journal' / 'sqlite' live there; made absolute); trial_id (int): the Optuna
            trial's id (not its number); trial_number (int): the table's trial number (messages);
            pruner (optuna.pruners.BasePruner): the pruner.

    Members (set by :func:`~arlo_dag.tuners.trials.run_trial`): ``metric`` (the seed's metric),
    ``seed_index`` (int); after reports: ``last_step``, ``last_value``, ``reports`` (list of
    ``(step, value)`` this process made).  The study and trial objects are opened on first use and
    never pickled.
    """

    def __init__(self, study_name: str | None, storage: Any, run_dir: str, trial_id: int, trial_number: int,
                 pruner: Any) -> None:
        self.study_name = study_name
        self.storage = storage
        self.run_dir = os.path.abspath(run_dir)
        self.trial_id = int(trial_id)
        self.trial_number = int(trial_number)
        self.pruner = pruner
        self.metric: Any = None
        self.seed_index, self.n_seeds = 0, 1
        self.last_step: int | None = None
        self.last_value = math.nan
        self.reports: list[tuple[int, float]] = []
        self._trial: Any = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_trial"] = None
        return state

    def for_seed(self, seed_index: int, metric: Any, n_seeds: int = 1) -> "EpochReporter":
        """Set the seed now training (its index in the trial's ``n_seeds`` seeds) and its metric; return self."""
        self.seed_index, self.metric, self.n_seeds = int(seed_index), metric, int(n_seeds)
        return self

    def _open_trial(self) -> Any:
        if self._trial is None:
            import optuna

            from arlo_dag.tuners.studies import make_storage

            storage = make_storage(self.storage, self.run_dir)
            study = optuna.load_study(study_name=self.study_name, storage=storage, pruner=self.pruner,
                                      sampler=optuna.samplers.RandomSampler())
            self._trial = optuna.trial.Trial(study, self.trial_id)
        return self._trial

    def evaluate(self, policy: Any, env: Any) -> float | None:
        """The metric's value of ``policy`` on ``env``, or None when it cannot be had (see the module
        docstring); the global generators and ``policy`` are left as they were."""
        metric = self.metric
        if metric is None or not getattr(metric, "can_evaluate", True) or getattr(metric, "requires_block", False):
            return None
        from arlo_dag.engine.output import BlockOutput

        states = _global_rng_states()
        try:
            out = BlockOutput(obj_name="pruning_epoch_output", env=env, verbosity=0, policy=copy.deepcopy(policy))
            value = copy.deepcopy(metric).evaluate(block_res=out, env=env)
            value = float(value)
        except Exception:  # noqa: BLE001 - a failing evaluation is the evaluation node's to report, not ours
            return None
        finally:
            _set_global_rng_states(states)
        return value if math.isfinite(value) else None

    def report(self, epoch: int, policy: Any, env: Any, n_epochs: int | None = None) -> None:
        """Evaluate, report at the step (see the module docstring).

        Args:
            epoch, policy, env, n_epochs: as :func:`report_epoch` takes them.

        Raises:
            optuna.TrialPruned: the pruner stops the trial.
        """
        value = self.evaluate(policy, env)
        if value is None:
            return
        import optuna

        step = self.seed_index * int(n_epochs or 0) + int(epoch)
        trial = self._open_trial()
        trial.report(value, step)
        self.last_step, self.last_value = step, value
        self.reports.append((step, value))
        if n_epochs is not None and epoch >= int(n_epochs) and self.seed_index >= self.n_seeds - 1:
            return  # the trial's last epoch: its work is done, it completes (pruning now would only waste it)
        if trial.should_prune():
            raise optuna.TrialPruned(f"trial {self.trial_number} pruned at step {step} (value {value:.6g})")
