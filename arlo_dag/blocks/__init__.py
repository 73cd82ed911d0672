"""Blocks: the four block kinds of the ARLO reference, pipelines and the reward metrics.

What it offers (loaded on first use, PEP 562): :class:`DataGeneration`, :class:`DataPreparation`,
:class:`FeatureEngineering`, :class:`ModelGeneration`; :class:`RLPipeline`, :class:`OnlineRLPipeline`,
:class:`OfflineRLPipeline`; :class:`DiscountedReward`, :class:`TDError`,
:class:`TimeSeriesRollingAverageDiscountedReward`, with :func:`batch_actions` (a policy's actions for a
batch of states) and :class:`BatchEvaluationWarning`; :func:`register_default_tuners` (the tuner
dictionary an automatic block of a kind of problem uses unless given one).  The submodules have their own ``__all__``.
"""

from arlo_dag.core.lazy_exports import lazy_face

# module -> the public names it defines (the top level, arlo_dag, offers those a pipeline file is written with)
_EXPORTS = {
    "arlo_dag.blocks.kinds": ["DataGeneration", "DataPreparation", "FeatureEngineering", "ModelGeneration"],
    "arlo_dag.blocks.pipeline": ["RLPipeline", "OnlineRLPipeline", "OfflineRLPipeline"],
    "arlo_dag.blocks.metrics": ["DiscountedReward", "TDError", "batch_actions", "BatchEvaluationWarning"],
    "arlo_dag.blocks.time_series": ["TimeSeriesRollingAverageDiscountedReward"],
    "arlo_dag.blocks.registry": ["register_default_tuners"],
}

__all__, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS)
