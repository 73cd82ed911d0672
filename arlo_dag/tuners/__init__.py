"""Tuners (§25-27): :class:`TunerOptuna` and :class:`TunerGenetic` (DEAP), sharing :class:`Tuner`.

A tuner is a search strategy (:mod:`arlo_dag.tuners.strategy`), a trial ledger
(:mod:`arlo_dag.tuners.ledger`) and its artefacts (:mod:`arlo_dag.tuners.artefacts`), joined by the
driver (:mod:`arlo_dag.tuners.driver`).  Trials are tasks on the executor (Dask when given a
:class:`~arlo_dag.engine.executor.DaskExecutor`); each learns through the shared store, so stages a
trial did not change are cache hits.
"""

from arlo_dag.tuners.base import DEFAULT_RUNS_DIR, Tuner
from arlo_dag.tuners.genetic import TUNING_MODES, GeneticStrategy, TunerGenetic
from arlo_dag.tuners.heatmap import create_explanatory_heatmap
from arlo_dag.tuners.ledger import TrialLedger
from arlo_dag.tuners.optuna_tuner import SAMPLERS, OptunaStrategy, TunerOptuna
from arlo_dag.tuners.strategy import Candidate, SearchStrategy
from arlo_dag.tuners.trials import TrialPool, TrialResult, run_trial

__all__ = ["Tuner", "TunerOptuna", "TunerGenetic", "SAMPLERS", "TUNING_MODES", "DEFAULT_RUNS_DIR",
           "TrialResult", "TrialPool", "run_trial", "create_explanatory_heatmap", "SearchStrategy", "Candidate",
           "OptunaStrategy", "GeneticStrategy", "TrialLedger"]
