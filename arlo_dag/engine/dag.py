"""Plans: a pipeline compiled to a DAG of stage nodes with content-hashed keys.

This module only computes: it builds :class:`StageNode` objects and their cache keys from blocks,
params, upstream keys, the environment's fingerprint and seeds.  It does no I/O; executors
(:mod:`arlo_dag.engine.executor`) carry a :class:`Plan` out against a store.
"""

from dataclasses import dataclass, field

from arlo_dag.core.errors import ArloValueError
from arlo_dag.core.spaces import space_to_dict
from arlo_dag.engine.metric import evaluation_stage
from arlo_dag.engine.output import UNHASHED_SETTINGS
from arlo_dag.identity.hashing import KeyBuilder, Unhashable, hash_value

__all__ = ["StageNode", "Source", "Plan", "compile_plan", "force_stages"]


@dataclass
class Source:
    """The inputs a plan starts from: a dataset and/or an environment spec."""

    train_data: object = None
    env: object = None
    key: object = ""
    unhashable_reason: str = ""

    @classmethod
    def of(cls, train_data, env):
        """The source of these inputs; its key is None (every stage then runs uncached, saying why)
        when the dataset or the environment cannot be hashed."""
        try:
            parts = {"train_data": None if train_data is None else _dataset_fingerprint(train_data),
                     "env": None if env is None else env.fingerprint()}
            return cls(train_data=train_data, env=env, key=hash_value(parts))
        except Unhashable as exc:
            return cls(train_data=train_data, env=env, key=None, unhashable_reason=f"the input cannot be hashed: {exc}")


@dataclass
class StageNode:
    """One stage run: a function, its params, where its inputs come from, and its cache key.

    Attributes:
        name (str): unique within the plan, e.g. ``'1:fqi'``.
        label (str): what progress bars and tables show (block class and name).
        fn (callable): the stage function ``fn(params, data, env, seed) -> BlockOutput``.
        params (dict): plain values passed to ``fn``.
        upstream (str, None): the node whose output feeds this one (None: the plan's source).
        seed (int): the stage's seed.
        key (str, None): the cache key, or None when the params could not be hashed.
        inject_upstream (bool): pass the upstream BlockOutput as ``params['upstream']``
            (evaluation nodes need the policy, not only data and env).
        merge_into_upstream (bool): the node's output only adds ``policy_eval`` to the upstream's.
        key_parts (dict): the digests the key is made of (see :func:`arlo_dag.identity.hashing.stage_key_parts`).
        force (bool): run the stage even when the store holds its output (``--recompute``).
    """

    name: str
    label: str
    fn: object
    params: dict
    upstream: object
    seed: int
    key: object = None
    unhashable_reason: str = ""
    inject_upstream: bool = False
    merge_into_upstream: bool = False
    stage_identity: dict = field(default_factory=dict)
    key_parts: dict = field(default_factory=dict)
    force: bool = False

    @property
    def block_name(self):
        """The name of the block (or ``'evaluate'``) this node runs: ``name`` without its index."""
        return self.name.split(":", 1)[-1]


@dataclass
class Plan:
    """A topologically ordered list of nodes and the source they start from."""

    source: Source
    nodes: list
    output: str = ""

    def node(self, name):
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(name)

    @property
    def keys(self):
        return [n.key for n in self.nodes]


def _dataset_fingerprint(ds):

    cols = ds.columns
    return hash_value({"class": type(ds), "columns": cols, "discrete": [ds.discrete_actions, ds.discrete_observations],
                       "obs": space_to_dict(ds.observation_space),
                       "act": space_to_dict(ds.action_space), "gamma": ds.gamma, "horizon": ds.horizon})


def stage_identity(owner_cls, fn):
    """What a stage is: its block class's name, the stage function (hashed, when the key is built,
    with all the code it reaches) and the version declared with ``@stage(version=...)``."""
    return {"block": f"{owner_cls.__module__}.{owner_cls.__qualname__}", "function": fn,
            "version": getattr(fn, "__arlo_stage_version__", "0")}


def make_node(name, label, identity, fn, params, upstream, upstream_key, env_fingerprint, seed, keys=None,
              upstream_reason="an upstream stage is not cached", **flags):
    """A node with its cache key (None when its params, or its upstream, cannot be hashed).

    Args:
        keys (KeyBuilder, None): the plan's key builder (shared so common code is walked once).
        upstream_reason (str): what the node says when ``upstream_key`` is None.
    """
    keys = keys or KeyBuilder()
    hashed = {k: v for k, v in params.items() if k not in UNHASHED_SETTINGS}
    key, parts = None, {}
    if upstream_key is None:
        reason = upstream_reason
    else:
        try:
            key, parts = keys.parts(identity, hashed, [upstream_key], env_fingerprint, seed)
            reason = ""
        except Unhashable as exc:
            reason = str(exc)
    return StageNode(name=name, label=label, fn=fn, params=params, upstream=upstream, seed=seed, key=key,
                     unhashable_reason=reason, stage_identity=identity, key_parts=parts, **flags)


def compile_plan(blocks, source, eval_metric=None):
    """Compile a chain of blocks (and an optional evaluation) into a :class:`Plan`.

    Args:
        blocks (list[Block]): in pipeline order, already checked.
        source (Source): the plan's inputs.
        eval_metric (Metric, None): when given, a final evaluation node evaluates the last block's
            output with it.

    A node whose upstream is uncacheable is uncacheable too.
    """
    nodes, upstream, upstream_key = [], None, source.key
    keys = KeyBuilder()
    env_fp = None if source.env is None or source.key is None else source.env.fingerprint()
    reason = source.unhashable_reason or "an upstream stage is not cached"
    for i, block in enumerate(blocks):
        identity = stage_identity(type(block), block.stage_function)
        node = make_node(f"{i}:{block.obj_name}", f"{type(block).__name__}({block.obj_name})", identity,
                         block.stage_function, block.stage_params(), upstream, upstream_key, env_fp, block.seeder,
                         keys=keys, upstream_reason=reason)
        nodes.append(node)
        upstream, upstream_key = node.name, node.key
    if eval_metric is not None:

        last = blocks[-1] if blocks else None
        identity = stage_identity(type(eval_metric), evaluation_stage)
        params = {"metric": eval_metric, "block": last}
        node = make_node(f"{len(blocks)}:evaluate", f"{type(eval_metric).__name__}({eval_metric.obj_name})",
                         identity, evaluation_stage, params, upstream, upstream_key, env_fp, eval_metric.seeder,
                         keys=keys, upstream_reason=reason, inject_upstream=True, merge_into_upstream=True)
        nodes.append(node)
        upstream = node.name
    return Plan(source=source, nodes=nodes, output=upstream)


def force_stages(plan, names):
    """Mark the nodes named in ``names`` (node names like ``'1:fqi'`` or block names like ``'fqi'``)
    and every node downstream of them to run even when the store holds their output.

    Returns:
        list[str]: the names of the nodes marked.

    Raises:
        ArloValueError: a name that matches no node (the message lists the stages there are).
    """
    wanted = set(names)
    missing = sorted(wanted - {n.name for n in plan.nodes} - {n.block_name for n in plan.nodes})
    if missing:
        raise ArloValueError(f"--recompute: no stage named {missing} in this plan; its stages are "
                             f"{[n.block_name for n in plan.nodes]}")
    forced = set()
    for node in plan.nodes:  # topological order: an upstream is always seen first
        if node.upstream in forced or {node.name, node.block_name} & wanted:
            node.force = True
            forced.add(node.name)
    return [n.name for n in plan.nodes if n.name in forced]
