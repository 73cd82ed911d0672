"""What happened to one node of a run: :class:`StageRecord` (hit, miss, forced or uncached, and why)."""

from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["StageRecord"]


@dataclass
class StageRecord:
    """What happened to one node.

    Attributes:
        name (str): the node's name.
        label (str): the node's label.
        key (str, None): the key of the entry that holds (or would hold) the output: the static key
            (``static_key``) when the stage read nothing outside it, else the variant key of the inputs
            it read (see :mod:`arlo_dag.engine.observed_index`); downstream stages are keyed on it.
        status (str): 'hit', 'miss', 'forced' (run although stored: ``--recompute``) or 'uncached'.
        seconds (float): how long the node took (run or load).
        reason (str): for 'uncached', why the stage could not be keyed; for a 'hit' that another run
            computed while this one waited for it, that fact and the wait.
        stored (str): for a stage that ran with a store, what became of its output: 'stored',
            'compressed (<ratio>x)' or 'skipped: <size>, <s> to compute vs <s> to store+load' (see
            :mod:`arlo_dag.engine.store_policy`); '' otherwise.
        static_key (str, None): the node's key as the plan computed it.
        observed (list[dict]): the run-time inputs the output depends on (files, environment
            variables, modules: see :mod:`arlo_dag.identity.observed`).
        lineage (str): the digest of the run-time inputs the output depends on, its own and its
            upstreams' (:func:`arlo_dag.engine.observed_index.lineage`); ``""`` when there are none.
    """

    name: str
    label: str
    key: str | None
    status: str
    seconds: float
    reason: str = ""
    stored: str = ""
    static_key: str | None = None
    observed: "list[dict[str, Any]] | None" = None  # a string: the hasher reads a dataclass's field types
    lineage: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The record as a plain dict."""
        return asdict(self)
