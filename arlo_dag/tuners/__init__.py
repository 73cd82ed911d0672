"""Tuners: :class:`TunerOptuna` and :class:`TunerGenetic` (DEAP), sharing :class:`Tuner`, and the automatic blocks.

A tuner is a search strategy (:mod:`arlo_dag.tuners.strategy`), a trial ledger
(:mod:`arlo_dag.tuners.ledger`) and its artefacts (:mod:`arlo_dag.tuners.artefacts`), joined by the
driver (:mod:`arlo_dag.tuners.driver`).  Trials are tasks on the executor (Dask when given a
:class:`~arlo_dag.engine.executor.DaskExecutor`); each learns through the shared store, so stages a
trial did not change are cache hits.

What it offers (loaded on first use, PEP 562):

- the tuners and their settings: :class:`Tuner`, :class:`TunerOptuna` (:data:`SAMPLERS`),
  :class:`TunerGenetic` (:data:`TUNING_MODES`), :data:`DEFAULT_RUNS_DIR`;
- their parts: :class:`SearchStrategy` and the :class:`Candidate` it proposes (:class:`OptunaStrategy`,
  :class:`GeneticStrategy`), :class:`TrialPool`, :func:`run_trial` and its :class:`TrialResult`,
  :class:`TrialLedger`;
- the automatic blocks (:class:`AutoModelGeneration`, :class:`AutoFeatureEngineering`,
  :class:`AutoRLPipeline`, :func:`automatic_model_generation_default`) and the stages they plan
  (:func:`tuner_stage`, :func:`selection_stage`);
- after a run: :func:`load_tuning`, :func:`create_explanatory_heatmap`.
"""

from arlo_dag.core.lazy_exports import lazy_face

# module -> the public names it defines (the top level, arlo_dag, offers those a pipeline file is written with)
_EXPORTS = {
    "arlo_dag.tuners.base": ["Tuner", "DEFAULT_RUNS_DIR"],
    "arlo_dag.tuners.optuna_tuner": ["TunerOptuna", "SAMPLERS", "OptunaStrategy"],
    "arlo_dag.tuners.genetic": ["TunerGenetic", "TUNING_MODES", "GeneticStrategy"],
    "arlo_dag.tuners.strategy": ["SearchStrategy", "Candidate"],
    "arlo_dag.tuners.trials": ["TrialPool", "TrialResult", "run_trial"],
    "arlo_dag.tuners.ledger": ["TrialLedger"],
    "arlo_dag.tuners.heatmap": ["create_explanatory_heatmap"],
    "arlo_dag.tuners.results": ["load_tuning"],
    "arlo_dag.tuners.automatic": ["AutoModelGeneration", "AutoFeatureEngineering", "AutoRLPipeline",
                                  "automatic_model_generation_default"],
    "arlo_dag.tuners.auto_nodes": ["tuner_stage", "selection_stage"],
}

__all__, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS)
