"""Pipelines: :class:`OnlineRLPipeline` and :class:`OfflineRLPipeline`.

A pipeline checks every consistency rule of the reference before any work, compiles its blocks to a
:class:`~arlo_dag.engine.dag.Plan` (one node per block, plus an evaluation node when it ends with a model
generation block) and hands it to an executor.  Params are exposed flat across blocks, each
hyper-parameter tagged with ``block_owner_flag`` (its block's index), keys ``'<obj_name>.<hp_name>'``.
"""

import copy
from collections.abc import Iterable, Sequence
from typing import Any

from arlo_dag.blocks.kinds import BLOCK_KINDS, DataGeneration, DataPreparation, ModelGeneration, kind_of
from arlo_dag.core.errors import ArloTypeError, PipelineConsistencyError
from arlo_dag.engine.block import Block
from arlo_dag.engine.metric import Metric
from arlo_dag.engine.output import BlockOutput, Capabilities
from arlo_dag.engine.run import plan_blocks, run_blocks
from arlo_dag.units.dataset import BaseDataSet
from arlo_dag.units.environment import env_info

__all__ = ["RLPipeline", "OnlineRLPipeline", "OfflineRLPipeline"]


class RLPipeline(Block):
    """Base of pipelines: an ordered list of blocks.

    Args:
        list_of_block_objects (list[Block]): DataGeneration, DataPreparation, FeatureEngineering,
            ModelGeneration blocks, in that order.
        eval_metric (Metric): the pipeline's metric (the ARLO reference asks it to be the same as its last block's).
        obj_name (str): the pipeline's name.
        seeder (int, 2), and the other :class:`AbstractUnit` arguments (``log_mode``,
            ``checkpoint_log_path``, ``verbosity``, ``n_jobs``, ``job_type``) by keyword, passed on as
            ``**unit_args`` to :class:`Block`.
    """

    capabilities = Capabilities()
    pipeline_kind: str | None = None

    def __init__(self, list_of_block_objects: Sequence[Block], eval_metric: Metric, obj_name: str, seeder: int = 2,
                 **unit_args: Any) -> None:
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, **unit_args)
        if not isinstance(list_of_block_objects, (list, tuple)):
            raise ArloTypeError(f"Pipeline '{obj_name}': 'list_of_block_objects' must be a list of blocks.")
        self.list_of_block_objects = list(list_of_block_objects)
        self.list_of_block_objects_upon_instantiation = copy.deepcopy(self.list_of_block_objects)

    # -- consistency ----------------------------------------------------------------------------------------
    def consistency_check(self, train_data: BaseDataSet | None = None, env: Any = None) -> bool:
        """Check the ARLO reference's consistency rules of a pipeline; raise :class:`PipelineConsistencyError`
        naming the rule."""
        blocks = self.list_of_block_objects
        name = self.obj_name
        if len(blocks) == 0:
            raise PipelineConsistencyError(f"Pipeline '{name}': 'list_of_block_objects' is empty.")
        for i, block in enumerate(blocks):
            if kind_of(block) is None:
                raise PipelineConsistencyError(
                    f"Pipeline '{name}': block {i} ({type(block).__name__}) is not a DataGeneration, DataPreparation, "
                    "FeatureEngineering or ModelGeneration block.")
        kinds = [BLOCK_KINDS.index(kind_of(b)) for b in blocks]
        for kind, label in ((DataGeneration, "DataGeneration"), (ModelGeneration, "ModelGeneration")):
            count = sum(isinstance(b, kind) for b in blocks)
            if count > 1:
                raise PipelineConsistencyError(f"Pipeline '{name}' has {count} {label} blocks: at most one is allowed.")
        for i in range(1, len(kinds)):
            if kinds[i] < kinds[i - 1]:
                raise PipelineConsistencyError(
                    f"Pipeline '{name}': block {i} ({type(blocks[i]).__name__}) comes after "
                    f"{type(blocks[i - 1]).__name__}; the order must be DataGeneration, DataPreparation, "
                    "FeatureEngineering, ModelGeneration.")
        names = [b.obj_name for b in blocks]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise PipelineConsistencyError(f"Pipeline '{name}': block names must be unique, {dup} repeat.")
        return True

    def default_pipeline_type(self) -> str:
        """A pipeline's type is its kind ('online' or 'offline'); it passes it to its blocks when it runs."""
        return self.pipeline_kind  # type: ignore[return-value]  # None only on the base class, never run

    def pre_learn_check(self, train_data: BaseDataSet | None = None, env: Any = None) -> bool:
        """The consistency rules of a pipeline; the blocks are checked, as steps of this pipeline's type, in
        :meth:`learn`."""
        self.consistency_check(train_data=train_data, env=env)
        return True

    # -- params -------------------------------------------------------------------------------------------------
    def get_params(self) -> dict[str, Any]:
        """Flat dict of the hyper-parameters of every ``is_parametrised`` block, tagged with ``block_owner_flag``."""
        entire = {}
        for k, block in enumerate(self.list_of_block_objects):
            if not block.is_parametrised:
                continue
            for hp_name, hp in (block.get_params() or {}).items():
                hp.block_owner_flag = k
                entire[f"{block.obj_name}.{hp_name}"] = hp
        return entire

    def set_params(self, new_params: dict[str, Any]) -> bool:
        """Give each block its hyper-parameters back, routed by ``block_owner_flag``.

        Raises:
            ArloTypeError: a nested dict, or a parameter without ``block_owner_flag``.
        """
        if not isinstance(new_params, dict):
            raise ArloTypeError(f"Pipeline '{self.obj_name}': 'new_params' must be a flat dict.")
        per_block: dict[Any, dict[str, Any]] = {}
        for key, hp in new_params.items():
            if isinstance(hp, dict):
                raise ArloTypeError(f"Pipeline '{self.obj_name}': 'new_params' must be flat; '{key}' is a dict.")
            owner = getattr(hp, "block_owner_flag", None)
            if owner is None or not 0 <= owner < len(self.list_of_block_objects):
                raise ArloTypeError(f"Pipeline '{self.obj_name}': parameter '{key}' has no valid 'block_owner_flag'.")
            per_block.setdefault(owner, {})[hp.hp_name] = hp
        for owner, params in per_block.items():
            self.list_of_block_objects[owner].set_params(params)
        self.list_of_block_objects_upon_instantiation = copy.deepcopy(self.list_of_block_objects)
        return True

    def stage_params(self) -> dict[str, Any]:
        return {"blocks": self.list_of_block_objects}

    def __arlo_hash__(self) -> dict[str, Any]:
        return {"class": type(self), "blocks": self.list_of_block_objects, "metric": self.eval_metric}

    def update_verbosity(self, new_verbosity: int) -> None:
        super().update_verbosity(new_verbosity)
        for block in self.list_of_block_objects:
            block.update_verbosity(new_verbosity)

    def get_info_MDP(self, latest: Any) -> Any:
        """MushroomRL's ``MDPInfo`` of an environment or dataset."""
        return latest.info if isinstance(latest, BaseDataSet) else env_info(latest)

    def analyse(self) -> Metric | None:
        raise NotImplementedError("analyse() is not implemented in the reference either.")

    # -- learning ------------------------------------------------------------------------------------------------
    def _needs_evaluation(self):

        return isinstance(self.list_of_block_objects[-1], ModelGeneration) and self.eval_metric.can_evaluate

    def _checked_evaluation_metric(self, train_data, env):
        """Check the pipeline on these inputs; return the metric its last stage is evaluated with (or None)."""
        self.pre_learn_check(train_data=train_data, env=env)
        return self.eval_metric if self._needs_evaluation() else None

    def plan(self, train_data: BaseDataSet | None = None, env: Any = None) -> Any:
        """The checked, compiled :class:`Plan` a :meth:`learn` on these inputs would run (nothing runs)."""
        metric = self._checked_evaluation_metric(train_data, env)
        return plan_blocks(self.list_of_block_objects, train_data=train_data, env=env, eval_metric=metric, owner=self,
                           pipeline_type=self.pipeline_type)

    def learn(self, train_data: BaseDataSet | None = None, env: Any = None, *, store: Any = None,
              executor: Any = None, progress: bool = True, recompute: Iterable[str] = ()) -> BlockOutput:
        """Learn the pipeline through the cache.

        Args:
            train_data (TabularDataSet, None), env (BaseEnvironment or EnvSpec, None): the inputs.
            store (Store, str, None, False): the cache; None uses ``$ARLO_DAG_CACHE`` or ``.arlo_cache``,
                False runs without one.
            executor (SerialExecutor or DaskExecutor, None): default serial.
            progress (bool, True): show a progress bar over the stages.
            recompute (list[str], ()): block names to run again although stored (and what is
                downstream of them).

        Returns:
            BlockOutput: the last block's output (``train_data``, ``env``, ``policy``) with ``policy_eval``
            when the pipeline ends with a model generation block.  Per-stage records (key, hit or
            miss, seconds) are in ``self.last_run.records``.

        Raises:
            PipelineConsistencyError, CapabilityError, ArloTypeError, ArloValueError: before any work.
        """
        metric = self._checked_evaluation_metric(train_data, env)
        result = run_blocks(self.list_of_block_objects, train_data=train_data, env=env, eval_metric=metric,
                            store=store, executor=executor, progress=progress, owner=self, recompute=recompute,
                            pipeline_type=self.pipeline_type)
        if metric is not None and result.output.policy_eval is not None:
            metric.eval_mean = result.output.policy_eval["eval_mean"]
            metric.eval_var = result.output.policy_eval["eval_var"]
        return result.output


class OnlineRLPipeline(RLPipeline):
    """A pipeline for online RL: no DataGeneration or DataPreparation blocks; needs ``env``."""

    pipeline_kind = "online"
    capabilities = Capabilities(online=True, offline=False)

    def consistency_check(self, train_data: BaseDataSet | None = None, env: Any = None) -> bool:
        super().consistency_check(train_data=train_data, env=env)
        for block in self.list_of_block_objects:
            if isinstance(block, (DataGeneration, DataPreparation)):
                raise PipelineConsistencyError(
                    f"Online pipeline '{self.obj_name}' cannot hold {type(block).__name__} '{block.obj_name}': "
                    "DataGeneration and DataPreparation blocks are offline only.")
        if env is None:
            raise PipelineConsistencyError(f"Online pipeline '{self.obj_name}' needs an 'env'.")
        return True


class OfflineRLPipeline(RLPipeline):
    """A pipeline for offline RL.

    Exactly one of: ``train_data`` given and no DataGeneration block, or ``train_data`` None, an
    ``env`` given and a DataGeneration block first.
    """

    pipeline_kind = "offline"
    capabilities = Capabilities(online=False, offline=True)

    def consistency_check(self, train_data: BaseDataSet | None = None, env: Any = None) -> bool:
        super().consistency_check(train_data=train_data, env=env)
        has_gen = any(isinstance(b, DataGeneration) for b in self.list_of_block_objects)
        if train_data is None and env is None:
            raise PipelineConsistencyError(f"Offline pipeline '{self.obj_name}': 'train_data' and 'env' are both None.")
        if train_data is not None and has_gen:
            raise PipelineConsistencyError(
                f"Offline pipeline '{self.obj_name}' got 'train_data' but holds a DataGeneration block: with a "
                "dataset given there is nothing to generate.")
        if train_data is None and not has_gen:
            raise PipelineConsistencyError(
                f"Offline pipeline '{self.obj_name}' got no 'train_data' and holds no DataGeneration block: "
                "nothing would produce a dataset from the 'env'.")
        return True
