"""The tuned search space in the plain form the plots need: :class:`ParamSpec`.

Built either from the tuner's hyper-parameters (:func:`space_of_hyperparameters`) or from a run
directory's ``problem.json`` (:func:`space_of_problem`, each ``param:<key>`` part's description), so
that a report can be drawn again for an old run directory without the tuner.
"""

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from arlo_dag.core.errors import ArloTypeError
from arlo_dag.tuners.identity import readable_choice
from arlo_dag.units.hyperparameter import Categorical, HyperParameter, Integer, Real

__all__ = ["ParamSpec", "space_of", "space_of_hyperparameters", "space_of_problem", "varying_keys"]

PARAM = "param:"


@dataclass(frozen=True)
class ParamSpec:
    """One tuned hyper-parameter: ``kind`` ('int', 'real' or 'categorical'), ``low``/``high`` (numbers),
    ``log`` (a log scale), ``choices`` (categorical: the readable possible values, or None)."""

    # the optional field types are strings, as the hasher reads a dataclass's field types
    kind: str
    low: "float | None" = None
    high: "float | None" = None
    log: bool = False
    choices: "tuple[Any, ...] | None" = None

    @property
    def numeric(self) -> bool:
        """True for 'int' and 'real'."""
        return self.kind in ("int", "real")

    def grid(self, n: int) -> np.ndarray:
        """``n`` points over the range (integers: at most one per integer; a log scale: geometric).

        Raises:
            TypeError: a spec without ``low`` / ``high`` (a categorical).
        """
        low, high = self.low, self.high
        if low is None or high is None:
            raise TypeError(f"ParamSpec.grid(): a '{self.kind}' spec has no range (low={low!r}, high={high!r}).")
        if self.kind == "int":
            return np.unique(np.round(np.linspace(low, high, min(n, int(high - low) + 1))).astype(int))
        if self.log and low > 0:
            return np.geomspace(low, high, n)
        return np.linspace(low, high, n)


def space_of_hyperparameters(tuned: dict[str, HyperParameter]) -> dict[str, ParamSpec]:
    """``{key: ParamSpec}`` of ``{key: HyperParameter}`` (Integer, Real, Categorical).

    Raises:
        ArloTypeError: a hyper-parameter of another type.
    """
    out: dict[str, ParamSpec] = {}
    for key, hp in tuned.items():
        if isinstance(hp, Categorical):
            values = None if hp.possible_values is None else tuple(readable_choice(v) for v in hp.possible_values)
            out[key] = ParamSpec("categorical", choices=values)
        elif isinstance(hp, (Integer, Real)):
            low, high = hp.range_of_values
            out[key] = ParamSpec("int" if isinstance(hp, Integer) else "real", float(low), float(high),
                                 bool(getattr(hp, "log", False)))
        else:
            raise ArloTypeError(f"space_of_hyperparameters(): '{key}' is a {type(hp).__name__}, not an Integer, Real "
                                "or Categorical.")
    return out


def space_of_problem(problem: dict[str, Any] | None, rows: Iterable[dict[str, Any]] = ()) -> dict[str, ParamSpec]:
    """``{key: ParamSpec}`` of the tuned (``to_mutate``) hyper-parameters described in ``problem.json``.

    Args:
        problem (dict): the run directory's ``problem.json``.
        rows (list[dict], ()): trial rows: a key whose description is missing or has no range gets one
            from the values the trials took.
    """
    parts = (problem or {}).get("parts") or {}
    out: dict[str, ParamSpec] = {}
    for name, part in parts.items():
        if not name.startswith(PARAM):
            continue
        desc: Any = part.get("description") or {}  # JSON read back
        if not desc.get("to_mutate", True):
            continue
        key = name[len(PARAM):]
        kind = {"Integer": "int", "Real": "real", "Categorical": "categorical"}.get(desc.get("type"))
        if kind == "categorical":
            values = desc.get("possible_values")
            out[key] = ParamSpec("categorical", choices=None if values is None else tuple(values))
        elif kind is not None:
            rng = desc.get("range_of_values")
            if isinstance(rng, (list, tuple)) and len(rng) == 2 and all(isinstance(v, (int, float)) for v in rng):
                out[key] = ParamSpec(kind, float(rng[0]), float(rng[1]), bool(desc.get("log", False)))
            else:
                out[key] = _spec_from_values(key, rows, kind)
    return _matched_to_table(out, rows)


def _matched_to_table(space: dict[str, ParamSpec], rows: Iterable[dict[str, Any]]) -> dict[str, ParamSpec]:
    """``space`` with its keys renamed to the trial table's ``param:<key>`` columns (a table may name a key
    ``fqi.x`` where ``problem.json`` says ``x``, or the other way round); a column no key matches gets a
    spec from the values the trials took."""
    columns = list(dict.fromkeys(k[len(PARAM):] for r in rows for k in r if k.startswith(PARAM)))
    if not columns:
        return space
    out = {}
    for key, spec in space.items():
        if key in columns:
            out[key] = spec
            continue
        near = [c for c in columns if c.endswith("." + key) or key.endswith("." + c)]
        out[near[0] if len(near) == 1 else key] = spec
    for column in columns:
        if column not in out:
            out[column] = _spec_from_values(column, rows)
    return out


def _spec_from_values(key: str, rows: Iterable[dict[str, Any]], kind: str | None = None) -> ParamSpec:
    values = [r.get(PARAM + key) for r in rows if r.get(PARAM + key) is not None]
    numbers = [v for v in values if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)]
    if values and len(numbers) == len(values) and kind != "categorical":
        if kind is None:
            kind = "int" if all(float(v).is_integer() for v in numbers) else "real"
        return ParamSpec(kind, float(min(numbers)), float(max(numbers)))
    return ParamSpec("categorical", choices=tuple(dict.fromkeys(values)))


def space_of(tuned: dict[str, Any] | None = None, problem: dict[str, Any] | None = None,
             rows: Iterable[dict[str, Any]] = ()) -> dict[str, ParamSpec]:
    """The space of ``tuned`` ({key: HyperParameter or ParamSpec}) when given, else of ``problem``.

    Args:
        tuned (dict, None): ``{key: HyperParameter}`` or ``{key: ParamSpec}``.
        problem (dict, None), rows (list[dict], ()): see :func:`space_of_problem`.

    Raises:
        ArloTypeError: a hyper-parameter that is not an Integer, Real or Categorical.
    """
    if tuned:
        if all(isinstance(v, ParamSpec) for v in tuned.values()):
            return dict(tuned)
        return space_of_hyperparameters(tuned)
    return space_of_problem(problem, rows)


def varying_keys(space: Iterable[str], rows: Iterable[dict[str, Any]]) -> tuple[list[str], dict[str, Any]]:
    """``(varying, constant)``: the keys of ``space`` whose value differs between ``rows``, and the others
    as ``{key: the one value}`` (None when no row has it)."""
    varying, constant = [], {}  # type: list[str], dict[str, Any]
    for key in space:
        seen: list[Any] = []
        for r in rows:
            v = r.get(PARAM + key)
            if v is not None and not (isinstance(v, float) and np.isnan(v)) and v not in seen:
                seen.append(v)
        if len(seen) > 1:
            varying.append(key)
        else:
            constant[key] = seen[0] if seen else None
    return varying, constant
