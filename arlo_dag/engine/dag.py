"""Plans: a pipeline compiled to a DAG of stage nodes with content-hashed keys.

This module only computes: it builds :class:`StageNode` objects and their cache keys from blocks,
params, upstream keys, the environment's fingerprint and seeds.  It does no I/O; executors
(:mod:`arlo_dag.engine.executor`) carry a :class:`Plan` out against a store.

**Node expansion.**  A block (or the evaluation metric) contributes its nodes to a plan through
``plan_nodes(ctx) -> list[NodeSpec]`` (a metric: ``plan_nodes(ctx, block)``), where ``ctx`` is a
:class:`PlanContext` (the run's pipeline type, whether a dataset and an environment reach the block,
its index).  The default (:meth:`arlo_dag.engine.block.Block.plan_nodes`) is one node running the
block's ``stage_function`` on its ``stage_params()``.  A composite block returns several specs:

- each :class:`NodeSpec` names a stage function, its params and seed, its ``upstream`` (the local
  name of an earlier spec of the same block, or :data:`UPSTREAM`: what enters the block) and its
  ``inputs`` (more local names; the stage then gets ``params['inputs'] = {local_name: BlockOutput}``);
- the specs are listed in a topological order (a spec refers only to earlier ones), local names
  unique; the **last** spec is the block's output (the node the next block reads);
- the plan names the last node ``'<i>:<obj_name>'`` (as a one-node block's) and the others
  ``'<i>:<obj_name>/<local name>'``; every node runs, is cached and shows in ``last_run.records``.

A node's key covers its stage's identity (the owner class, the function with all the code it
reaches, its ``@stage`` version), its hashed params, the keys of its upstream and of every input,
the environment's fingerprint and its seed; a node one of whose upstreams is uncacheable is
uncacheable too.
"""

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from dataclasses import replace as _replace
from typing import Any

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.spaces import space_to_dict
from arlo_dag.engine.budget import Budget, node_budget
from arlo_dag.engine.output import PIPELINE_TYPES, UNHASHED_SETTINGS
from arlo_dag.identity.hashing import KeyBuilder, Unhashable, hash_value

__all__ = ["StageNode", "Source", "Plan", "NodeSpec", "PlanContext", "UPSTREAM", "compile_plan", "force_stages",
           "graft_specs", "plan_of_specs", "StageFunction"]

UPSTREAM = "<upstream>"
"""The ``upstream`` (or an ``inputs`` entry) of a :class:`NodeSpec` that means: what enters the block
(the previous block's output, or the plan's source for the first block)."""

StageFunction = Callable[..., Any]
"""A stage: ``fn(params, data, env, seed) -> BlockOutput``, or ``fn(params, data, env, seed, context)`` when it
declares a ``context`` parameter (see :mod:`arlo_dag.engine.stage_context`)."""


@dataclass(frozen=True)
class Source:
    """The inputs a plan starts from: a dataset and/or an environment spec.

    Attributes:
        train_data (BaseDataSet, None): the dataset.
        env (EnvSpec, None): the environment spec.
        key (str, None): the digest of both; None when one cannot be hashed (every stage then runs uncached).
        unhashable_reason (str): why ``key`` is None.
    """

    train_data: Any = None
    env: Any = None
    key: str | None = ""
    unhashable_reason: str = ""

    @classmethod
    def of(cls, train_data: Any, env: Any) -> "Source":
        """The source of these inputs.

        Args:
            train_data (BaseDataSet, None): the dataset.
            env (EnvSpec, None): the environment spec.

        Returns:
            Source: its key is None (every stage then runs uncached, saying why) when the dataset or the
            environment cannot be hashed.
        """
        try:
            parts = {"train_data": None if train_data is None else _dataset_fingerprint(train_data),
                     "env": None if env is None else env.fingerprint()}
            return cls(train_data=train_data, env=env, key=hash_value(parts))
        except Unhashable as exc:
            return cls(train_data=train_data, env=env, key=None, unhashable_reason=f"the input cannot be hashed: {exc}")


@dataclass(frozen=True)
class PlanContext:
    """What a block knows when it contributes its nodes (``plan_nodes(ctx)``).

    Attributes:
        pipeline_type (str): 'online' or 'offline': the run's, passed in (never read off the block).
        has_data (bool): a dataset reaches the block (given, or made by an upstream data generation).
        has_env (bool): an environment reaches the block.
        index (int): the block's position in the chain.

    Raises:
        ArloValueError: ``pipeline_type`` is not one of the pipeline types.
    """

    pipeline_type: str
    has_data: bool = False
    has_env: bool = False
    index: int = 0

    def __post_init__(self) -> None:
        if self.pipeline_type not in PIPELINE_TYPES:
            raise ArloValueError(f"PlanContext: 'pipeline_type' must be one of {PIPELINE_TYPES}, got "
                                 f"{self.pipeline_type!r}.")

    def replace(self, **changes: Any) -> "PlanContext":
        """A copy with some members changed.

        Args:
            **changes: the members to change, by name.

        Returns:
            PlanContext: the copy.
        """
        return _replace(self, **changes)


@dataclass
class NodeSpec:
    """One node a block contributes to a plan (see the module docstring).

    Attributes:
        name (str): local name, unique among the block's specs ('' is fine for the last, output spec).
        fn (callable): the stage ``fn(params, data, env, seed) -> BlockOutput`` (it may declare a ``context``
            parameter: :mod:`arlo_dag.engine.stage_context`).
        params (dict): plain values passed to ``fn`` (``block_verbosity`` is not hashed).
        seed (int): the stage's seed.
        upstream (str): :data:`UPSTREAM` or the local name of an earlier spec: where ``data``/``env`` come from.
        inputs (tuple[str]): further local names (or :data:`UPSTREAM`) whose outputs the stage gets as
            ``params['inputs']``, a dict keyed by those names.
        owner (type, None): the class named in the stage's identity (default: the block's class).
        label (str): what progress bars show (default: ``Class(obj_name/name)``).
        inject_upstream (bool): also pass the upstream BlockOutput as ``params['upstream']``.
        merge_into_upstream (bool): the output only adds ``policy_eval`` to the upstream's output.
    """

    # the field types are as they were: a stage's key covers this class (a block's ``plan_nodes`` builds it)
    name: str
    fn: object
    params: dict  # type: ignore[type-arg]
    seed: object
    upstream: str = UPSTREAM
    inputs: tuple = ()  # type: ignore[type-arg]
    owner: object = None
    label: str = ""
    inject_upstream: bool = False
    merge_into_upstream: bool = False


def graft_specs(specs: Iterable[NodeSpec], prefix: str, upstream: str = UPSTREAM) -> list[NodeSpec]:
    """Specs of another block re-rooted inside a composite block's specs.

    Local names get ``prefix + '/'`` (the last spec, the grafted block's output, is named ``prefix``)
    and what entered the grafted block (:data:`UPSTREAM`) becomes ``upstream``.

    Args:
        specs (list[NodeSpec]): the grafted block's specs.
        prefix (str): the local name they are grafted under.
        upstream (str, UPSTREAM): a local name of the composite, or :data:`UPSTREAM`.

    Returns:
        list[NodeSpec]: the re-rooted specs.
    """
    specs = list(specs)

    def rename(ref: str) -> str:
        return upstream if ref == UPSTREAM else f"{prefix}/{ref}"

    out = []
    for pos, spec in enumerate(specs):
        name = prefix if pos == len(specs) - 1 else f"{prefix}/{spec.name}"
        out.append(_replace(spec, name=name, upstream=rename(spec.upstream),
                            inputs=tuple(rename(r) for r in spec.inputs)))
    return out


@dataclass(frozen=True)
class StageNode:
    """One stage run: a function, its params, where its inputs come from, and its cache key.

    A node is immutable once compiled: what changes it (``--recompute``, the run's name, a rebased key)
    builds a new one with :func:`dataclasses.replace`.

    Attributes:
        name (str): unique within the plan, e.g. ``'1:fqi'`` or ``'1:rfs/data_gen'``.
        label (str): what progress bars and tables show (block class and name).
        fn (callable): the stage function ``fn(params, data, env, seed) -> BlockOutput`` (or with ``context``).
        params (dict): plain values passed to ``fn`` (never a runtime service: those are the stage's
            :class:`~arlo_dag.engine.stage_context.StageContext`).
        upstream (str, None): the node whose output feeds this one (None: the plan's source).
        seed (int): the stage's seed.
        key (str, None): the cache key, or None when the params could not be hashed.
        unhashable_reason (str): why ``key`` is None.
        inject_upstream (bool): pass the upstream BlockOutput as ``params['upstream']``
            (evaluation nodes need the policy, not only data and env).
        merge_into_upstream (bool): the node's output only adds ``policy_eval`` to the upstream's.
        stage_identity (dict): the stage's identity (see :func:`stage_identity`).
        key_parts (dict): the digests the key is made of (see :func:`arlo_dag.identity.hashing.stage_key_parts`).
        force (bool): run the stage even when the store holds its output (``--recompute``).
        inputs (dict): ``{local_name: node_name}`` of further nodes whose outputs the stage gets as
            ``params['inputs']`` (``{local_name: BlockOutput}``).
        group (str): the block (``obj_name``) or ``'evaluate'`` this node belongs to.
        pipeline (str): the name of the plan's owner (set by the run, recorded in the entry's metadata,
            not in its key).
        budget (Budget, None): its budget continuation (budget param, value, family key), see
            :mod:`arlo_dag.engine.continuation`.
        observe (dict): what recording its run needs (see :meth:`arlo_dag.identity.hashing.KeyBuilder.parts`).
    """

    name: str
    label: str
    fn: "StageFunction"  # generic annotations as strings: the hasher reads a dataclass's field types
    params: "dict[str, Any]"
    upstream: str | None
    seed: Any
    key: str | None = None
    unhashable_reason: str = ""
    inject_upstream: bool = False
    merge_into_upstream: bool = False
    stage_identity: "dict[str, Any]" = field(default_factory=dict)
    key_parts: "dict[str, Any]" = field(default_factory=dict)
    force: bool = False
    inputs: "dict[str, str]" = field(default_factory=dict)
    group: str = ""
    pipeline: str = ""
    budget: Budget | None = None
    observe: "dict[str, Any]" = field(default_factory=dict)

    @property
    def block_name(self) -> str:
        """The name of the block (or ``'evaluate'``) this node belongs to."""
        return self.group or self.name.split(":", 1)[-1]

    @property
    def upstreams(self) -> list[str | None]:
        """The names of every node this one reads (its upstream first; None: the source)."""
        return [self.upstream, *self.inputs.values()]


@dataclass(frozen=True)
class Plan:
    """A topologically ordered tuple of nodes and the source they start from (immutable: see
    :meth:`with_nodes`).

    Attributes:
        source (Source): the plan's inputs.
        nodes (tuple[StageNode]): in topological order.
        output (str): the name of the node whose output is the run's.
        block_outputs (tuple[str]): for each block of the chain, the node that is its output.
    """

    source: Source
    nodes: "tuple[StageNode, ...]"
    output: str | None = ""
    block_outputs: "tuple[str, ...]" = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", tuple(self.nodes))
        object.__setattr__(self, "block_outputs", tuple(self.block_outputs))

    def node(self, name: str) -> StageNode:
        """The node called ``name``.

        Raises:
            KeyError: no node has that name.
        """
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(name)

    def group(self, block_name: str) -> list[StageNode]:
        """The nodes a block (by ``obj_name``, or ``'evaluate'``) contributed, in plan order."""
        return [n for n in self.nodes if n.block_name == block_name]

    def with_nodes(self, change: Callable[[StageNode], StageNode]) -> "Plan":
        """A copy of the plan whose nodes are ``change(node)`` (names and order must stay).

        Args:
            change (callable): ``change(node) -> StageNode``, e.g. ``lambda n: replace(n, pipeline='x')``.

        Returns:
            Plan: the new plan (this one is unchanged).
        """
        return _replace(self, nodes=tuple(change(n) for n in self.nodes))

    @property
    def keys(self) -> list[str | None]:
        """The nodes' keys, in plan order."""
        return [n.key for n in self.nodes]


def _dataset_fingerprint(ds: Any) -> str:
    cols = ds.columns
    return str(hash_value({"class": type(ds), "columns": cols, "discrete": [ds.discrete_actions, ds.discrete_observations],
                       "obs": space_to_dict(ds.observation_space),
                       "act": space_to_dict(ds.action_space), "gamma": ds.gamma, "horizon": ds.horizon}))


def stage_identity(owner_cls: type, fn: StageFunction) -> dict[str, Any]:
    """What a stage is: its block class's name, the stage function (hashed, when the key is built,
    with all the code it reaches) and the version declared with ``@stage(version=...)``.

    Args:
        owner_cls (type): the class named in the identity.
        fn (callable): the stage function.

    Returns:
        dict: ``{'block', 'function', 'version'}``.
    """
    return {"block": f"{owner_cls.__module__}.{owner_cls.__qualname__}", "function": fn,
            "version": getattr(fn, "__arlo_stage_version__", "0")}


def make_node(name: str, label: str, identity: dict[str, Any], fn: StageFunction, params: dict[str, Any],
              upstream: str | None, upstream_key: str | None, env_fingerprint: str | None, seed: Any,
              keys: KeyBuilder | None = None, upstream_reason: str = "an upstream stage is not cached",
              input_keys: Sequence[str | None] = (), **flags: Any) -> StageNode:
    """A node with its cache key (None when its params, or one of its upstreams, cannot be hashed).

    Args:
        name, label (str): the node's name and label.
        identity (dict): the stage's identity (:func:`stage_identity`).
        fn (callable): the stage function.
        params (dict): its params (``UNHASHED_SETTINGS`` left out of the key).
        upstream (str, None): the upstream node's name (None: the source).
        upstream_key (str, None): its key.
        env_fingerprint (str, None): the environment's fingerprint.
        seed (int): the stage's seed.
        keys (KeyBuilder, None): the plan's key builder (shared so common code is walked once).
        upstream_reason (str): what the node says when an upstream key is None.
        input_keys (tuple): the keys of the node's further inputs (after ``upstream_key``).
        **flags: further :class:`StageNode` members.

    Returns:
        StageNode: the keyed node.
    """
    keys = keys or KeyBuilder()
    hashed = {k: v for k, v in params.items() if k not in UNHASHED_SETTINGS}
    key: str | None = None
    parts: dict[str, Any] = {}
    upstream_keys = [upstream_key, *input_keys]
    if any(k is None for k in upstream_keys):
        reason = upstream_reason
    else:
        try:
            key, parts = keys.parts(identity, hashed, [k for k in upstream_keys if k is not None], env_fingerprint,
                                    seed)
            reason = ""
        except Unhashable as exc:
            reason = str(exc)
    observe = parts.get("observe") or {}
    return StageNode(name=name, label=label, fn=fn, params=params, upstream=upstream, seed=seed, key=key,
                     unhashable_reason=reason, stage_identity=identity, key_parts=parts, observe=observe, **flags)


class _Builder:
    """Turns each block's specs into keyed nodes, appended in topological order."""

    def __init__(self, source: Source) -> None:
        self.source = source
        self.keys = KeyBuilder()
        self.env_fp: str | None = None if source.env is None or source.key is None else source.env.fingerprint()
        self.reason = source.unhashable_reason or "an upstream stage is not cached"
        self.nodes: list[StageNode] = []
        self.key_of: dict[str | None, str | None] = {None: source.key}
        self.budget_of: dict[str, Budget | None] = {}  # node name -> its budget continuation

    def add_group(self, index: int, base: str, owner: Any, specs: Any, upstream: str | None) -> str:
        """Add one block's specs; return the name of its output node.

        Raises:
            ArloTypeError: ``specs`` is not a non-empty list of NodeSpec.
            ArloValueError: a spec's name is empty or repeated, it reads an unknown spec, lists the source
                among its inputs, or has no seed.
        """
        what = f"'{base}' ({type(owner).__name__})"
        if not isinstance(specs, (list, tuple)) or not specs or not all(isinstance(s, NodeSpec) for s in specs):
            raise ArloTypeError(f"{what}: plan_nodes() must return a non-empty list of NodeSpec, got {specs!r:.100}.")
        local: dict[str, str | None] = {UPSTREAM: upstream}
        for pos, spec in enumerate(specs):
            last = pos == len(specs) - 1
            _check_spec(what, spec, last, local)
            name = f"{index}:{base}" if last else f"{index}:{base}/{spec.name}"
            cls = spec.owner or type(owner)
            label = spec.label or (f"{type(owner).__name__}({base})" if last else
                                   f"{type(owner).__name__}({base}/{spec.name})")
            up = local[spec.upstream]
            inputs = {r: str(local[r]) for r in spec.inputs}
            node = make_node(name, label, stage_identity(cls, spec.fn), spec.fn, spec.params, up, self.key_of[up],
                             self.env_fp, spec.seed, keys=self.keys, upstream_reason=self.reason,
                             input_keys=tuple(self.key_of[n] for n in inputs.values()),
                             inject_upstream=spec.inject_upstream, merge_into_upstream=spec.merge_into_upstream,
                             inputs=inputs, group=base)
            budget = node_budget(cls, spec.params, node.key_parts, None if up is None else self.budget_of.get(up))
            node = _replace(node, budget=budget)
            self.nodes.append(node)
            self.key_of[name] = node.key
            self.budget_of[name] = node.budget
            local[spec.name] = name
        return self.nodes[-1].name


def _check_spec(what: str, spec: NodeSpec, last: bool, local: dict[str, str | None]) -> None:
    """Raise ArloValueError when ``spec`` cannot join the group (``local``: the names seen so far)."""
    if spec.name in local or (not spec.name and not last):
        raise ArloValueError(f"{what}: node spec name {spec.name!r} is empty or repeated; each spec but the "
                             "last needs a unique local name.")
    refs = [spec.upstream, *spec.inputs]
    unknown = [r for r in refs if r not in local]
    if unknown:
        raise ArloValueError(f"{what}: node spec {spec.name!r} reads {unknown}, which is neither UPSTREAM nor "
                             f"an earlier spec (earlier: {[k for k in local if k != UPSTREAM]}).")
    if any(local[r] is None for r in spec.inputs):
        raise ArloValueError(f"{what}: node spec {spec.name!r} lists the plan's source among its 'inputs'; "
                             "read it as 'upstream' instead.")
    if spec.seed is None:
        raise ArloValueError(f"{what}: node spec {spec.name!r} has no seed.")


def compile_plan(blocks: Sequence[Any], source: Source, eval_metric: Any = None,
                 pipeline_type: str | None = None) -> Plan:
    """Compile a chain of blocks (and an optional evaluation) into a :class:`Plan`.

    A node whose upstream is uncacheable is uncacheable too.

    Args:
        blocks (list[Block]): in pipeline order, already checked; each contributes the nodes of its
            ``plan_nodes(ctx)`` (one node by default).
        source (Source): the plan's inputs.
        eval_metric (Metric, None): when given, its ``plan_nodes(ctx, last_block)`` (one evaluation
            node by default) evaluate the last block's output.
        pipeline_type (str, None): 'online' or 'offline', given to every block in its
            :class:`PlanContext`; None: each block's own ``pipeline_type``.

    Returns:
        Plan: the compiled (immutable) plan.

    Raises:
        ArloTypeError / ArloValueError: a block's ``plan_nodes`` returns malformed specs.
    """
    builder = _Builder(source)
    upstream = None
    has_data, has_env = source.train_data is not None, source.env is not None
    block_outputs = []
    last_type = pipeline_type
    for i, block in enumerate(blocks):
        last_type = pipeline_type or block.pipeline_type
        ctx = PlanContext(pipeline_type=str(last_type), has_data=has_data, has_env=has_env, index=i)
        upstream = builder.add_group(i, block.obj_name, block, block.plan_nodes(ctx), upstream)
        block_outputs.append(upstream)
        has_data = has_data or bool(block.generates_data)
    if eval_metric is not None:
        last = blocks[-1] if blocks else None
        ctx = PlanContext(pipeline_type=last_type or "offline", has_data=has_data, has_env=has_env,
                          index=len(blocks))
        upstream = builder.add_group(len(blocks), "evaluate", eval_metric, eval_metric.plan_nodes(ctx, last),
                                     upstream)
    return Plan(source=source, nodes=tuple(builder.nodes), output=upstream, block_outputs=tuple(block_outputs))


def plan_of_specs(owner: Any, base: str, specs: Sequence[NodeSpec], source: Source) -> Plan:
    """A :class:`Plan` of one group of specs (a metric's or a block's own nodes, run on ``source``):
    how a unit runs its nodes outside a pipeline (e.g. a metric's direct ``evaluate()``).

    Args:
        owner: the unit the specs are of (its class names the stages).
        base (str): the group's name.
        specs (list[NodeSpec]): the specs.
        source (Source): the plan's inputs.

    Returns:
        Plan: the one-group plan.

    Raises:
        ArloTypeError / ArloValueError: malformed specs.
    """
    builder = _Builder(source)
    output = builder.add_group(0, base, owner, specs, None)
    return Plan(source=source, nodes=tuple(builder.nodes), output=output)


def force_stages(plan: Plan, names: Iterable[str]) -> Plan:
    """The plan with the nodes named in ``names`` (node names like ``'1:fqi'`` or block names like
    ``'fqi'``, which mark every node of that block) and every node downstream of them marked to run even
    when the store holds their output (``StageNode.force``).

    Args:
        plan (Plan): the plan (unchanged).
        names (list[str]): the stages to recompute.

    Returns:
        Plan: a new plan; ``[n.name for n in new.nodes if n.force]`` are the nodes marked.

    Raises:
        ArloValueError: a name that matches no node (the message lists the stages there are).
    """
    wanted = set(names)
    missing = sorted(wanted - {n.name for n in plan.nodes} - {n.block_name for n in plan.nodes})
    if missing:
        raise ArloValueError(f"--recompute: no stage named {missing} in this plan; its stages are "
                             f"{list(dict.fromkeys(n.block_name for n in plan.nodes))}")
    forced: set[str] = set()
    for node in plan.nodes:  # topological order: an upstream is always seen first
        if any(u in forced for u in node.upstreams) or {node.name, node.block_name} & wanted:
            forced.add(node.name)
    return plan.with_nodes(lambda n: _replace(n, force=True) if n.name in forced else n)
