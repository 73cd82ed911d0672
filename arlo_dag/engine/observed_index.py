"""The entries of one stage that differ only in what it read while it ran, found from its static key.

A stage that read nothing outside its static key (the common case) is stored under that key.  A stage
that read files, environment variables or modules (see :mod:`arlo_dag.identity.observed`) is stored
under a *variant key*, the digest of the static key and of those inputs, and the static key's small
index file ``<root>/observed/<key[:2]>/<key>.json`` lists its variants, newest first, each with its
inputs.  A lookup re-checks each variant's inputs against the machine as it is now and loads the first
that holds, so entries that differ only in an input coexist: a file edited back finds its old entry.

The index is only a hint: a variant's key is recomputed from the static key and the inputs it lists
before it is used, so an index that was tampered with can point only at the entry those very inputs
would have produced (which, in a signed store, its manifest's signature vouches for).  It keeps the
:data:`MAX_VARIANTS` newest variants; an index lost in a race between two writers costs a recomputation,
never a wrong hit.
"""

import hashlib
import json
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from arlo_dag.identity.observed import check_inputs, inputs_digest

if TYPE_CHECKING:
    Inputs = list[dict[str, Any]]  # the run-time inputs a stage read, as recorded (:mod:`arlo_dag.identity.observed`)
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.dag import StageNode

__all__ = ["variant_key", "read_variants", "add_variant", "matching_variant", "rebased", "lineage", "MAX_VARIANTS",
           "index_path"]

MAX_VARIANTS = 16


def variant_key(base: str, inputs: "Inputs") -> str:
    """The store key of the entry of static key ``base`` whose run read ``inputs``."""
    return hashlib.sha256(f"observed:{base}:{inputs_digest(inputs)}".encode()).hexdigest()


def index_path(store: "Store", base: str) -> str:
    """Where the index of ``base``'s variants lives in ``store``."""
    return store.aux_path("observed", base[:2], f"{base}.json")


def read_variants(store: "Store", base: str) -> list[dict[str, Any]]:
    """The variants indexed for ``base``, newest first: ``[{'key', 'inputs'}]`` (``[]`` when none).

    Variants whose key does not match their inputs are dropped.
    """
    path = index_path(store, base)
    try:
        record = json.loads(store.backend.read_bytes(path, fresh=True))
    except (FileNotFoundError, OSError, ValueError):
        return []
    variants = record.get("variants") if isinstance(record, dict) else None
    if not isinstance(variants, list):
        return []
    out = []
    for v in variants:
        if isinstance(v, dict) and isinstance(v.get("inputs"), list) and v.get("key") == variant_key(base, v["inputs"]):
            out.append(v)
    return out


def add_variant(store: "Store", base: str, key: str, inputs: "Inputs") -> bool:
    """Put the variant ``key`` (with its ``inputs``) first in ``base``'s index (best effort: an index that
    cannot be written costs a later recomputation, never the run); True when it was written."""
    variants = [v for v in read_variants(store, base) if v["key"] != key]
    variants.insert(0, {"key": key, "inputs": inputs})
    payload = json.dumps({"base": base, "variants": variants[:MAX_VARIANTS]}, separators=(",", ":")).encode()
    path = index_path(store, base)
    try:
        store.backend.write_atomic(path, payload)
    except OSError:
        return False
    return True


def matching_variant(store: "Store", base: str) -> "tuple[str | None, Inputs | None, list[str]]":
    """``(key, inputs, changes)``: the newest variant of ``base`` whose inputs all hold now (``key`` None
    when none does) and, for each variant passed over, the sentence saying what changed."""
    changes: list[str] = []
    for v in read_variants(store, base):
        why = check_inputs(v["inputs"])
        if why is None:
            return v["key"], v["inputs"], changes
        changes.append(why)
    return None, None, changes


def lineage(observed: "Inputs", upstream_lineages: Sequence[str]) -> str:
    """The digest of every run-time input an output depends on: the inputs its own stage read
    (``observed``) and its upstreams' lineages; ``""`` when there are none (the common case).

    It does not depend on the node's own key, so the nodes of one budget family (which differ only in
    the budget) share it when they read the same inputs.
    """
    if not observed and not any(upstream_lineages):
        return ""
    own = inputs_digest(observed) if observed else ""
    return hashlib.sha256(f"lineage:{own}:{list(upstream_lineages)}".encode()).hexdigest()


def rebased(node: "StageNode", upstream_lineages: Sequence[str]) -> "StageNode":
    """``node`` keyed on what its upstreams read at run time, when one of them read anything.

    Args:
        node (StageNode): a node with a key.
        upstream_lineages (list[str]): the :func:`lineage` of each upstream's and input's output.

    The plan keys a node on its upstreams' plan keys; an upstream whose stage (or one of its own
    upstreams) read files or variables is stored under a variant key, and its downstream nodes are keyed
    on the lineage of those inputs too, so a change of what it read reaches them.  A budget node's family
    moves with the lineage only (not with the budget's value), so the points of one family are continued
    from while the inputs hold, and not once they change.
    """
    if not any(upstream_lineages):
        return node
    upstream = list(upstream_lineages)
    digest = hashlib.sha256(f"rebased:{node.key}:{upstream}".encode()).hexdigest()
    budget = node.budget
    if budget is not None:
        budget = replace(budget, family=hashlib.sha256(f"rebased:{budget.family}:{upstream}".encode()).hexdigest())
    return replace(node, key=digest, budget=budget)
