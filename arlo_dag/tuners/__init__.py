"""Tuners (§25-27): :class:`TunerOptuna` and :class:`TunerGenetic` (DEAP), sharing :class:`Tuner`.

Trials are tasks on the executor (Dask when given a :class:`~arlo_dag.executor.DaskExecutor`); each
learns through the shared store, so stages a trial did not change are cache hits.
"""

from .base import DEFAULT_RUNS_DIR, Tuner
from .cli import find_tuners, tune_from_namespace
from .genetic import TUNING_MODES, TunerGenetic
from .heatmap import create_explanatory_heatmap
from .optuna_tuner import SAMPLERS, TunerOptuna
from .trials import TrialPool, TrialResult, run_trial

__all__ = ["Tuner", "TunerOptuna", "TunerGenetic", "SAMPLERS", "TUNING_MODES", "DEFAULT_RUNS_DIR",
           "TrialResult", "TrialPool", "run_trial", "create_explanatory_heatmap", "find_tuners",
           "tune_from_namespace"]
