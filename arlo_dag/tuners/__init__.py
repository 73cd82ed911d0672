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
  :class:`TrialPool` / :class:`TrialResult`, which run one trial on the executor, and the stages an
  automatic block plans (:func:`tuner_stage`, :func:`selection_stage`).

A tuner is a search strategy (:mod:`arlo_dag.tuners.strategy`), a trial ledger
(:mod:`arlo_dag.tuners.ledger`) and its artefacts (:mod:`arlo_dag.tuners.artefacts`), joined by the
driver (:mod:`arlo_dag.tuners.driver`).  Trials are tasks on the executor (Dask when given a
:class:`~arlo_dag.engine.executor.DaskExecutor`); each learns through the shared store, so stages a
trial did not change are cache hits (running the trials on a cluster: ``docs/clusters.md``).

The names load on first use (PEP 562): importing the package imports none of its modules.
"""

from arlo_dag.core.lazy_exports import lazy_face

# module -> the public names it defines (the top level, arlo_dag, offers those a pipeline file is written with)
_EXPORTS = {
    # the tuners
    "arlo_dag.tuners.base": ["Tuner", "DEFAULT_RUNS_DIR"],
    "arlo_dag.tuners.optuna_tuner": ["TunerOptuna", "SAMPLERS", "OptunaStrategy"],
    "arlo_dag.tuners.genetic": ["TunerGenetic", "TUNING_MODES", "GeneticStrategy"],
    # a tuning read back
    "arlo_dag.tuners.results": ["load_tuning", "TuningRun"],
    "arlo_dag.tuners.report": ["write_report"],
    "arlo_dag.tuners.heatmap": ["create_explanatory_heatmap"],
    # automatic blocks and the stages they plan
    "arlo_dag.tuners.automatic": ["AutoModelGeneration", "AutoFeatureEngineering", "AutoRLPipeline",
                                  "automatic_model_generation_default"],
    "arlo_dag.tuners.auto_nodes": ["tuner_stage", "selection_stage"],
    # building blocks of a search
    "arlo_dag.tuners.strategy": ["SearchStrategy", "Candidate"],
    "arlo_dag.tuners.ledger": ["TrialLedger"],
    "arlo_dag.tuners.trials": ["TrialPool", "TrialResult", "run_trial"],
}

__all__, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS)
