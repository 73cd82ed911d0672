"""Tuners: search the hyper-parameters of a block or a pipeline, each trial a cached run of its stages.

What the package offers:

- the tuners: :class:`TunerOptuna` (Optuna's samplers ``SAMPLERS``, or Hyperband over a block's declared
  budget) and :class:`TunerGenetic` (a DEAP genetic algorithm, ``TUNING_MODES``), both built on
  :class:`Tuner` (checks, the run directory under ``DEFAULT_RUNS_DIR``, seeds, the held-out
  re-evaluation, ``summary.json`` and the report);
- reading a finished (or interrupted) tuning back: :func:`load_tuning` (a :class:`TuningRun`) and
  :func:`write_report` (``report.html`` for any run directory); :func:`create_explanatory_heatmap`
  draws the hyper-parameter heatmap from trial rows;
- the automatic blocks, which run several tuners and keep the best: :class:`AutoModelGeneration`,
  :class:`AutoFeatureEngineering`, :class:`AutoRLPipeline` (and
  :func:`automatic_model_generation_default`, the default tuners of a problem);
- the parts a new search strategy is made of: :class:`SearchStrategy` (``ask`` / ``tell`` /
  ``is_done``) and its :class:`Candidate`, the two strategies :class:`OptunaStrategy` and
  :class:`GeneticStrategy`, the trial table :class:`TrialLedger`, and :func:`run_trial` /
  :class:`TrialPool` / :class:`TrialResult`, which run one trial on the executor.

A tuner is a search strategy (:mod:`arlo_dag.tuners.strategy`), a trial ledger
(:mod:`arlo_dag.tuners.ledger`) and its artefacts (:mod:`arlo_dag.tuners.artefacts`), joined by the
driver (:mod:`arlo_dag.tuners.driver`).  Trials are tasks on the executor (Dask when given a
:class:`~arlo_dag.engine.executor.DaskExecutor`); each learns through the shared store, so stages a
trial did not change are cache hits (running the trials on a cluster: ``docs/clusters.md``).
"""

from arlo_dag.tuners.automatic import (
    AutoFeatureEngineering,
    AutoModelGeneration,
    AutoRLPipeline,
    automatic_model_generation_default,
)
from arlo_dag.tuners.base import DEFAULT_RUNS_DIR, Tuner
from arlo_dag.tuners.genetic import TUNING_MODES, GeneticStrategy, TunerGenetic
from arlo_dag.tuners.heatmap import create_explanatory_heatmap
from arlo_dag.tuners.ledger import TrialLedger
from arlo_dag.tuners.optuna_tuner import SAMPLERS, OptunaStrategy, TunerOptuna
from arlo_dag.tuners.report import write_report
from arlo_dag.tuners.results import TuningRun, load_tuning
from arlo_dag.tuners.strategy import Candidate, SearchStrategy
from arlo_dag.tuners.trials import TrialPool, TrialResult, run_trial

__all__ = [
    # the tuners
    "Tuner", "TunerOptuna", "TunerGenetic", "SAMPLERS", "TUNING_MODES", "DEFAULT_RUNS_DIR",
    # a tuning read back
    "load_tuning", "TuningRun", "write_report", "create_explanatory_heatmap",
    # automatic blocks
    "AutoModelGeneration", "AutoFeatureEngineering", "AutoRLPipeline", "automatic_model_generation_default",
    # building blocks of a search
    "SearchStrategy", "Candidate", "OptunaStrategy", "GeneticStrategy", "TrialLedger",
    "TrialResult", "TrialPool", "run_trial",
]
