"""The engine: plans of stages, their runs on an executor, and the content-addressed store.

What it offers (loaded on first use, PEP 562):

- writing blocks and metrics: :class:`Block`, :func:`stage`, :class:`BlockOutput`, :class:`Capabilities`,
  :class:`Metric`, :class:`SomeSpecificMetric`, :func:`evaluation_stage`;
- plans: :func:`compile_plan` turns a block's stage specs (:class:`NodeSpec`, joined by :data:`UPSTREAM`,
  compiled in a :class:`PlanContext`; :func:`graft_specs` nests one block's specs in another's) into a
  :class:`Plan` of :class:`StageNode` and :class:`Source` nodes;
- running: :class:`SerialExecutor`, :class:`DaskExecutor`, :func:`make_executor`, and what a run
  returns (:class:`RunResult`, one :class:`StageRecord` per stage);
- the store: :class:`Store`, :data:`DEFAULT_CACHE_DIR`, :class:`EntriesNotStoredWarning`.

Each submodule (``arlo_dag.engine.dag``, ``.executor``, ``.cache``, ...) has its own ``__all__``.
"""

from arlo_dag.core.lazy_exports import lazy_face

# module -> the public names it defines (the top level, arlo_dag, offers those a pipeline file is written with)
_EXPORTS = {
    "arlo_dag.engine.block": ["Block"],
    "arlo_dag.engine.output": ["BlockOutput", "Capabilities", "stage"],
    "arlo_dag.engine.metric": ["Metric", "SomeSpecificMetric", "evaluation_stage"],
    "arlo_dag.engine.dag": ["Plan", "Source", "StageNode", "compile_plan", "NodeSpec", "PlanContext", "UPSTREAM",
                            "graft_specs"],
    "arlo_dag.engine.executor": ["SerialExecutor", "DaskExecutor", "make_executor", "RunResult", "StageRecord"],
    "arlo_dag.engine.cache": ["Store", "DEFAULT_CACHE_DIR"],
    "arlo_dag.engine.writer": ["EntriesNotStoredWarning"],
}

__all__, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS)
