"""A node's budget: which hyper-parameter of its block is the budget, and the family key of its points.

:func:`node_budget` is what a plan computes for each node (``StageNode.budget``); what the engine does
with it (resume from a stored point, store the points a stage offers) is in
:mod:`arlo_dag.engine.continuation`.
"""

import numbers
from collections.abc import Mapping
from typing import Any

from arlo_dag.core.errors import ArloTypeError
from arlo_dag.engine.point_index import Budget
from arlo_dag.identity.hashing import hash_value

__all__ = ["Budget", "node_budget", "declared_budget"]


def declared_budget(owner_cls: type) -> tuple[str, ...]:
    """The budget a block class declares (``budget_params``): ``()`` or one hyper-parameter's name.

    Args:
        owner_cls (type): the block class.

    Returns:
        tuple[str]: its ``budget_params``.

    Raises:
        ArloTypeError: ``budget_params`` is not a tuple (or list) of at most one name.
    """
    names = getattr(owner_cls, "budget_params", ())
    if isinstance(names, str) or not isinstance(names, (tuple, list)) or not all(isinstance(n, str) for n in names):
        raise ArloTypeError(f"{owner_cls.__qualname__}.budget_params must be a tuple of hyper-parameter names, got "
                            f"{names!r:.80}.")
    if len(names) > 1:
        raise ArloTypeError(f"{owner_cls.__qualname__}.budget_params names {list(names)}: a block has one budget "
                            "(the counter its points are ordered by); the others belong in the family key.")
    return tuple(names)


def node_budget(owner_cls: type, params: Mapping[str, Any], key_parts: Mapping[str, Any],
                upstream_budget: Budget | None = None) -> Budget | None:
    """The :class:`Budget` of a node whose class declares ``budget_params``, or None.

    A node has a budget when its params hold the declared one (a plain int >= 0), or when it does not
    but its upstream has that budget (the evaluation node of an online block follows its training
    node: it has the training's budget value).  In the family key an upstream with the same budget
    (name and value) is represented by its family: the upstream's output at any budget is a function
    of its family and that budget, so the node's points at ``k`` are too.

    Args:
        owner_cls (type): the class named in the node's identity.
        params (dict): the node's params.
        key_parts (dict): the node's key digests (``{}`` when it has no key: no budget then).
        upstream_budget (Budget, None): the budget of the node's upstream, if any.

    Returns:
        Budget, None: the node's budget.

    Raises:
        ArloTypeError: ``budget_params`` is not a tuple of at most one name.
    """
    names = declared_budget(owner_cls)
    if not names or not key_parts:
        return None
    name = names[0]
    follows = upstream_budget is not None and upstream_budget.name == name
    if name in params:
        value = params[name]
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
            return None
    elif upstream_budget is not None and follows:
        value = upstream_budget.value
    else:
        return None
    family_parts = {k: key_parts.get(k) for k in ("code", "upstream", "env", "seed", "python")}
    family_parts["params"] = {k: v for k, v in (key_parts.get("params") or {}).items() if k != name}
    if upstream_budget is not None and follows and upstream_budget.value == int(value) and family_parts["upstream"]:
        family_parts["upstream"] = [{"family": upstream_budget.family}, *family_parts["upstream"][1:]]
    return Budget(name=name, value=int(value), family=hash_value({"budget_family": name, **family_parts}))
