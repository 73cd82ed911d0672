"""``--explain``: what a run would do, and why each miss misses.

Every run records its plan — per stage, the key and the digests it is made of (see
:func:`arlo_dag.identity.hashing.stage_key_parts`) — in the store, under ``plans/<pipeline name>.json``.
:func:`explain_plan` compares a new plan with that record and the store's contents, without running
anything: a stage is a hit when the store holds its key; for a miss it names what changed since the
last run of that pipeline — which code (the functions and classes whose own code or module-level
values changed, not their callers), which param, the environment, an upstream stage, the seed, the
Python version — or says that the stage was never run, was forced, cannot be keyed, or that its
entry has left the store.

This module only reads and compares; the record is written by :func:`record_plan`.
"""

import json
import re
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

from arlo_dag.engine import continuation, observed_index
from arlo_dag.identity.observed import describe_input

if TYPE_CHECKING:
    Record = dict[str, Any]  # a plan record, or one node's part of it (JSON)
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.dag import Plan, StageNode

__all__ = ["record_plan", "load_plan_record", "explain_plan", "format_explanation", "StageExplanation"]

_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


class StageExplanation:
    """What ``--explain`` says of one stage.

    Attributes:
        name (str): the node name; label (str): block class and name; key (str, None);
        status (str): 'hit', 'miss', 'forced' or 'uncached'; reasons (list[str]): for a miss, what changed;
        observed (list[dict]): for a hit on an entry whose stage read files, variables or modules at run
        time, those inputs (checked again: each still holds); widened (list[dict]): the run-time lookups
        found in the stage's code (``where``, ``what``, ``action``).
    """

    __slots__ = ("name", "label", "key", "status", "reasons", "observed", "widened")

    def __init__(self, name: str, label: str, key: str | None, status: str, reasons: Iterable[str],
                 observed: Iterable[dict[str, Any]] = (), widened: Iterable[dict[str, Any]] = ()) -> None:
        self.name, self.label, self.key, self.status, self.reasons = name, label, key, status, list(reasons)
        self.observed = list(observed)  # the run-time inputs of the entry a hit would load
        self.widened = list(widened)  # the run-time lookups the key was widened for, with what was done

    def as_dict(self) -> dict[str, Any]:
        """The attributes as a dict (what ``--explain --json`` prints)."""
        return {s: getattr(self, s) for s in self.__slots__}

    def __repr__(self) -> str:
        return f"StageExplanation({self.name}, {self.status}, {self.reasons})"


def _record_path(store: "Store", plan_name: str) -> str:
    return store.aux_path("plans", f"{_SAFE.sub('_', plan_name) or 'pipeline'}.json")


def _node_record(node: "StageNode", code: dict[str, Any]) -> "Record":
    """A node's key and parts; its code trace goes to the plan's shared ``code`` table (by name)."""
    parts = dict(node.key_parts)
    trace = parts.pop("code_trace", None) or {}
    for name, entry in trace.items():
        code.setdefault(name, entry)
    return {"label": node.label, "key": node.key, "parts": parts, "code": sorted(trace)}


def _node_parts(record: "Record", code: dict[str, Any]) -> dict[str, Any]:
    """A recorded node's parts with its code trace put back."""
    parts = dict(record.get("parts") or {})
    parts["code_trace"] = {name: code[name] for name in record.get("code", ()) if name in code}
    return parts


def record_plan(store: "Store", plan_name: str, plan: "Plan") -> bool:
    """Write ``plan``'s keys and their parts as the last run of ``plan_name`` (best effort: a store
    that cannot take it only loses the explanation, never the run); True when it was written."""
    code: dict[str, Any] = {}
    record = {"plan": plan_name, "nodes": {n.name: _node_record(n, code) for n in plan.nodes}, "code": code}
    payload = json.dumps(record, separators=(",", ":")).encode()
    try:  # under a unique temporary name first: trials on several workers record the same plan
        store.backend.write_atomic(_record_path(store, plan_name), payload)
    except OSError:
        return False
    return True


def load_plan_record(store: "Store", plan_name: str) -> "Record | None":
    """The record of the last run of ``plan_name`` (None when there is none)."""
    try:
        record = json.loads(store.backend.read_bytes(_record_path(store, plan_name)))
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def _changed_code(old_trace: dict[str, Any] | None,
                  new_trace: dict[str, Any] | None) -> tuple[list[str], list[str]]:
    """Names of the user functions and classes that changed themselves (not only through a callee)."""
    old_trace, new_trace = old_trace or {}, new_trace or {}
    changed = {n for n, v in new_trace.items() if n not in old_trace or old_trace[n]["digest"] != v["digest"]}
    leaves = [n for n in sorted(changed) if not any(c in changed for c in new_trace[n]["calls"] if c != n)]
    removed = sorted(set(old_trace) - set(new_trace))
    return leaves, removed


def _reasons(node: "StageNode", old: "Record | None", old_parts: dict[str, Any] | None) -> list[str]:
    """What changed since ``old`` (the node's record from the last run; ``old_parts`` its parts)."""
    if old is None:
        return ["not run before in this pipeline (no record of its previous key)"]
    if old["key"] == node.key:
        return ["its entry is no longer in the store (removed, or damaged and dropped)"]
    if old["key"] is None:
        return ["it was not cached last time"]
    a, b = old_parts or {}, node.key_parts
    out = [*_code_reasons(a, b), *_param_reasons(a, b), *_context_reasons(a, b)]
    return out or ["its key changed"]


def _code_reasons(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """What changed of the Python version and the code between the key parts ``a`` (old) and ``b`` (new)."""
    out = []
    if a.get("python") != b.get("python"):
        out.append(f"the Python version changed ({a.get('python')} -> {b.get('python')})")
    if a.get("code") != b.get("code"):
        leaves, removed = _changed_code(a.get("code_trace"), b.get("code_trace"))
        libs = _libraries_changed(a.get("libraries"), b.get("libraries"))
        what = []
        if leaves:
            what.append("code changed: " + ", ".join(leaves[:8]) + (" ..." if len(leaves) > 8 else ""))
        if removed:
            what.append("code no longer reached: " + ", ".join(removed[:5]))
        if libs:
            what.append(f"library versions changed: {libs}")
        out.extend(what or ["code changed: the declared stage version"])
    return out


def _param_reasons(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """Which params were added, removed or changed between the key parts ``a`` (old) and ``b`` (new)."""
    out = []
    pa, pb = a.get("params") or {}, b.get("params") or {}
    for name in sorted(set(pa) | set(pb)):
        if name not in pa:
            out.append(f"param {name!r} added")
        elif name not in pb:
            out.append(f"param {name!r} removed")
        elif pa[name] != pb[name]:
            libs = _libraries_changed((a.get("param_libraries") or {}).get(name),
                                      (b.get("param_libraries") or {}).get(name))
            out.append(f"param {name!r} changed" + (f" (library versions changed: {libs})" if libs else ""))
    return out


def _context_reasons(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """What changed of the environment, the upstream keys and the seed between the key parts ``a`` and ``b``."""
    out = []
    if a.get("env") != b.get("env"):
        out.append("the environment changed")
    if a.get("upstream") != b.get("upstream"):
        out.append("an upstream stage's key changed")
    if a.get("seed") != b.get("seed"):
        out.append(f"the seed changed ({a.get('seed')} -> {b.get('seed')})")
    return out


def _libraries_changed(old: Iterable[str] | None, new: Iterable[str] | None) -> str:
    """``'scikit-learn==1.9.1 -> scikit-learn==1.9.2'``-style text for the distributions that changed."""
    before, after = set(old or ()), set(new or ())
    gone, came = sorted(before - after), sorted(after - before)
    return ", ".join(gone) + (" -> " if gone and came else "") + ", ".join(came) if (gone or came) else ""


def explain_plan(plan: "Plan", store: "Store | None", plan_name: str) -> list[StageExplanation]:
    """Say, per stage of ``plan``, whether it would hit the store and, for a miss, why.

    Args:
        plan (Plan): a compiled plan (nothing is run).
        store (Store, None): the store the run would use (None: every stage runs uncached).
        plan_name (str): the pipeline's name, whose last recorded run the plan is compared with.

    Returns:
        list[StageExplanation]: in plan order.  A stage downstream of a miss misses too; its
        reason is then its upstream unless something of its own changed as well.
    """
    record = load_plan_record(store, plan_name) if store is not None else None
    old_nodes, old_code = (record or {}).get("nodes", {}), (record or {}).get("code", {})
    out: list[StageExplanation] = []
    missed: set[str] = set()
    found: dict[str, str] = {}  # node name -> the lineage of the run-time inputs its stored output depends on
    for node in plan.nodes:
        widened = (node.observe or {}).get("dynamic", [])
        if node.key is None or store is None:
            reason = node.unhashable_reason or "no store"
            out.append(StageExplanation(node.name, node.label, node.key, "uncached", [reason], widened=widened))
            missed.add(node.name)
            continue
        if node.force:
            out.append(StageExplanation(node.name, node.label, node.key, "forced", ["--recompute"], widened=widened))
            missed.add(node.name)
            continue
        ups = [found[u] for u in node.upstreams if u in found]
        looked_up = observed_index.rebased(node, ups)
        looked_up_key = looked_up.key or node.key  # a rebased key of a keyed node is a key too
        upstream_missed = [u for u in node.upstreams if u in missed]
        if upstream_missed:  # its upstream's new output, and so its key, is known only once that runs
            old = old_nodes.get(node.name)
            own = [r for r in _reasons(node, old, None if old is None else _node_parts(old, old_code))
                   if r not in ("an upstream stage's key changed", "its key changed",
                                "its entry is no longer in the store (removed, or damaged and dropped)")]
            out.append(StageExplanation(node.name, node.label, looked_up.key, "miss",
                                        own or [f"its upstream {upstream_missed[0]} misses"], widened=widened))
            missed.add(node.name)
            continue
        if store.contains(looked_up_key):
            found[node.name] = observed_index.lineage([], ups)
            out.append(StageExplanation(node.name, node.label, looked_up.key, "hit", [], widened=widened))
            continue
        key, observed, changes = observed_index.matching_variant(store, looked_up_key)
        if key is not None and store.contains(key):
            found[node.name] = observed_index.lineage(observed or [], ups)
            out.append(StageExplanation(node.name, node.label, key, "hit", [], observed=observed or (), widened=widened))
            continue
        old = old_nodes.get(node.name)
        reasons = [f"an input it read at run time changed: {c}" for c in changes[:3]]
        if not reasons:
            reasons = _reasons(node, old, None if old is None else _node_parts(old, old_code))
        note = continuation.explain_note(looked_up, store)  # the stored point it would resume from
        if note:
            reasons.append(note)
        out.append(StageExplanation(node.name, node.label, looked_up.key, "miss", reasons, widened=widened))
        missed.add(node.name)
    return out


def format_explanation(explanations: Sequence[StageExplanation], title: str = "") -> str:
    """A text table of :func:`explain_plan`'s answer, headed by ``title`` (default ``""``: no heading)."""
    lines = [f"== {title}: plan (nothing run)"] if title else []
    width = max((len(e.label) for e in explanations), default=5)
    for e in explanations:
        head = f"  {e.label.ljust(width)}  {e.status:<8}  {(e.key or '-')[:12]}"
        lines.append(head + ("  " + "; ".join(e.reasons) if e.reasons else ""))
        pad = " " * (width + 4)
        for item in e.observed:
            lines.append(f"{pad}read at run time: {describe_input(item)}")
        for d in e.widened:
            lines.append(f"{pad}looked up at run time: {d['what']} at {d['where']}: {d['action']}")
    return "\n".join(lines)
