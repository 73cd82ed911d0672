"""The identity of a tuning problem: what binds a run directory (and its Optuna study) to a tuning.

A tuning resumes only what was started for the *same problem*.  The problem is split into parts,
each with its own fingerprint (:func:`arlo_dag.identity.hashing.hash_value`) and a readable description:

- ``block``: the classes, code versions, settings and seeders of the tuned block (of every block of a
  pipeline), and their metrics;
- ``param:<flat name>``: one part per hyper-parameter (``<block obj_name>.<key>``, see :func:`flat_names`): its type, value, range or possible values,
  ``to_mutate``, ``type_of_mutation`` (and ``log``);
- ``metric``: the tuner's metric (class, seeder, ``config()``);
- ``input_loader``: its class and settings;
- ``inputs``: the ``train_data`` / ``env`` given to ``tune()``;
- ``seeds``: the tuner's ``seeder``, ``n_seeds`` and the tuning seeds drawn from them;
- ``sampler``: the tuner's class and search settings (each tuner adds its own).

What only says how long to search (``n_trials``, ``max_time_seconds``, ``n_generations``) or how
to report it (verbosity, progress, ``output_save_periodicity``, ``n_holdout_seeds``) is not part of
the problem: raising ``n_trials`` resumes and goes on.

The whole fingerprint is the hash of the parts' fingerprints.  A part that cannot be hashed
(:class:`~arlo_dag.identity.hashing.Unhashable`) gets a fresh random fingerprint, so that such a problem is
never resumed (it is always treated as new) and the reason is recorded.

``problem.json`` in the run directory holds the fingerprint, the parts and their descriptions;
:func:`explain_changes` compares two of them part by part and says, in words, what changed.
"""

import datetime
import json
import math
import os
import re
import uuid
from collections.abc import Iterable
from typing import Any

import numpy as np

from arlo_dag.blocks.pipeline import RLPipeline
from arlo_dag.identity.hashing import Unhashable, hash_value
from arlo_dag.units.environment import as_env_spec
from arlo_dag.units.hyperparameter import Categorical, HyperParameter

# ``tuner`` is a Tuner, typed Any: importing its class here would make an import cycle
__all__ = ["PROBLEM_FILE", "FORMAT", "flat_names", "readable", "readable_choice", "choice_index", "problem_identity",
           "read_problem", "write_problem", "explain_changes", "mask_url"]

PROBLEM_FILE = "problem.json"
# 2: the trial table names params by flat name ('<block>.<key>') for every tuner and holds lists as lists
FORMAT = 2

# AbstractUnit plumbing: how an object logs and runs, not what it computes.
_PLUMBING = {"logger", "local_prng", "verbosity", "log_mode", "checkpoint_log_path", "n_jobs", "job_type", "backend",
             "prefer", "obj_name"}


def flat_names(block: Any, keys: Iterable[str]) -> dict[str, str]:
    """``{key: flat name}`` of hyper-parameter keys of ``block``: a pipeline's keys (``'<block>.<hp>'``) as they
    are, a block's as ``'<obj_name>.<key>'``: the one naming of the problem, the trial table and the studies."""
    return {k: k if isinstance(block, RLPipeline) else f"{block.obj_name}.{k}" for k in keys}


def _qualname(value: Any) -> str:
    return getattr(value, "__qualname__", None) or getattr(value, "__name__", None) or type(value).__qualname__


def readable(value: Any, depth: int = 0) -> Any:
    """A JSON-able, readable form of ``value`` (for ``problem.json`` and log messages; not an identity).

    Args:
        value: anything.
        depth (int, 0): the nesting level reached (containers deeper than 6 levels read ``'...'``).
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else repr(f)
    if depth > 6:
        return "..."
    if isinstance(value, (list, tuple)):
        return [readable(v, depth + 1) for v in value]
    if isinstance(value, dict):
        return {str(k): readable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        if value.size <= 16 and value.dtype != object:
            return value.tolist()
        return f"array(shape={list(value.shape)}, dtype={value.dtype})"
    if isinstance(value, type) or callable(value) and hasattr(value, "__qualname__"):
        return _qualname(value)
    if type(value).__repr__ is not object.__repr__:
        text = repr(value)
        if " at 0x" not in text:
            return text if len(text) <= 200 else text[:197] + "..."
    try:  # an object with the default repr: its class and a short fingerprint tell two of them apart
        return f"{type(value).__qualname__}#{hash_value(value)[:8]}"
    except Unhashable:
        return type(value).__qualname__


def readable_choice(value: Any) -> Any:
    """The readable form of a categorical value in the trial table: numbers, strings, bools and None
    as they are, lists / tuples / dicts as JSON text, classes and functions by name, others by repr
    (or class and short fingerprint)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(readable(value))
    return readable(value)


def choice_index(hp: Categorical, value: Any) -> int | None:
    """The index of ``value`` in the Categorical ``hp``'s ``possible_values`` (same type), None if absent."""
    return hp.index_of(value, same_type=True)


# -- the parts ------------------------------------------------------------------------------------------------
def _hp_part(hp: HyperParameter) -> tuple[dict[str, Any], dict[str, Any]]:

    ident: dict[str, Any] = {"type": type(hp), "value": hp.current_actual_value, "to_mutate": bool(hp.to_mutate)}
    desc: dict[str, Any] = {"type": type(hp).__name__, "value": readable(hp.current_actual_value), "to_mutate": bool(hp.to_mutate)}
    if isinstance(hp, Categorical):
        ident["possible_values"] = hp.possible_values
        desc["possible_values"] = None if hp.possible_values is None else [readable(v) for v in hp.possible_values]
    else:
        ident["range_of_values"] = getattr(hp, "range_of_values", None)
        ident["type_of_mutation"] = getattr(hp, "type_of_mutation", None)
        desc["range_of_values"] = readable(ident["range_of_values"])
        desc["type_of_mutation"] = ident["type_of_mutation"]
        if getattr(hp, "log", False):
            ident["log"] = desc["log"] = True
    return ident, desc


def _block_part(block: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """Identity and description of a block (or pipeline) apart from its hyper-parameters."""
    blocks = getattr(block, "list_of_block_objects", None)
    metric = getattr(block, "eval_metric", None)
    if blocks is not None:
        parts = [_block_part(b) for b in blocks]
        return ({"class": type(block), "metric": metric, "blocks": [p[0] for p in parts]},
                {"class": type(block).__name__, "obj_name": block.obj_name, "blocks": [p[1] for p in parts]})
    settings = {}
    if hasattr(block, "stage_settings"):
        settings = {k: v for k, v in block.stage_settings().items() if k != "block_verbosity"}
    ident: dict[str, Any] = {"class": type(block), "stage_version": getattr(block, "stage_version", None),
             "seeder": getattr(block, "seeder", None), "metric": metric, "settings": settings}
    desc: dict[str, Any] = {"class": type(block).__name__, "obj_name": block.obj_name, "seeder": getattr(block, "seeder", None),
            "metric": None if metric is None else f"{type(metric).__name__} '{metric.obj_name}'"}
    if not getattr(block, "is_parametrised", True):  # its hyper-parameters are not in get_params(): fixed values
        values = {k: hp.current_actual_value for k, hp in (getattr(block, "algo_params", None) or {}).items()}
        ident["fixed_params"] = values
        desc["fixed_params"] = readable(values)
    return ident, desc


def _loader_settings(loader: Any) -> dict[str, Any]:
    return {k: v for k, v in sorted(vars(loader).items()) if k not in _PLUMBING and not k.startswith("_")}


def problem_identity(tuner: Any, train_data: Any, env: Any, sampler_settings: dict[str, Any],
                     extra_parts: dict[str, tuple[Any, Any]] | None = None) -> dict[str, Any]:
    """The parts of ``tuner``'s problem: ``{"fingerprint", "parts": {name: {"fingerprint", "description"}},
    "unhashable": {name: reason}}``.

    Args:
        tuner (Tuner): the tuner (its block, metric, input loader, seeds).
        train_data, env: what ``tune()`` was given.
        sampler_settings (dict): the tuner's search settings (JSON-able values).
        extra_parts (dict, None): ``{name: (identity, description)}`` of more parts (Optuna: ``storage``).

    A part that cannot be hashed is not an error: it gets a random fingerprint and its reason goes to
    ``unhashable``.
    """

    metric, loader = tuner.eval_metric, tuner.input_loader
    raw: dict[str, tuple[Any, Any]] = {}
    block_ident, block_desc = _block_part(tuner.block_to_opt)
    raw["block"] = (block_ident, block_desc)
    params = tuner.block_to_opt.get_params() or {}
    flat = flat_names(tuner.block_to_opt, params)
    for key, hp in sorted(params.items()):
        raw[f"param:{flat[key]}"] = _hp_part(hp)
    raw["metric"] = (metric, {"class": type(metric).__name__, "obj_name": metric.obj_name, "seeder": metric.seeder,
                              "config": readable(metric.config())})
    settings = _loader_settings(loader)
    raw["input_loader"] = ({"class": type(loader), "seeder": loader.seeder, "settings": settings},
                           {"class": type(loader).__name__, "seeder": loader.seeder, "settings": readable(settings)})
    spec = as_env_spec(env) if env is not None else None
    raw["inputs"] = ({"train_data": train_data, "env": spec},
                     {"train_data": None if train_data is None else f"{type(train_data).__name__} of "
                                                                      f"{len(train_data)} samples",
                      "env": None if spec is None else readable(spec)})
    seeds = {"seeder": int(tuner.seeder), "n_seeds": int(tuner.n_seeds), "tuning_seeds": list(tuner._tuning_seeds())}
    raw["seeds"] = (seeds, seeds)
    raw["sampler"] = (sampler_settings, readable(sampler_settings))
    raw.update(extra_parts or {})
    parts, unhashable = {}, {}
    for name, (ident, desc) in raw.items():
        try:
            fp = hash_value(ident)
        except Unhashable as exc:
            fp = "unhashable-" + uuid.uuid4().hex
            unhashable[name] = str(exc)
        parts[name] = {"fingerprint": fp, "description": desc}
    fingerprint = hash_value({"format": FORMAT, "parts": {k: v["fingerprint"] for k, v in parts.items()}})
    return {"format": FORMAT, "fingerprint": fingerprint, "parts": parts, "unhashable": unhashable}


# -- problem.json ---------------------------------------------------------------------------------------------
def read_problem(run_dir: str) -> dict[str, Any] | None:
    """The ``problem.json`` of ``run_dir``, or None when there is none (or it cannot be read)."""
    path = os.path.join(run_dir, PROBLEM_FILE)
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and "fingerprint" in data else None


def write_problem(run_dir: str, problem: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """Write ``problem.json`` (atomically) into ``run_dir``: ``problem``, the ``extra`` fields and the time
    it was written; return what was written.

    Raises:
        OSError: the file cannot be written.
    """
    data = {**problem, **extra, "written": datetime.datetime.now().isoformat(timespec="seconds")}
    path = os.path.join(run_dir, PROBLEM_FILE)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=2, default=str)
    os.replace(tmp, path)
    return data


_HP_WORDS = {"range_of_values": "the search range", "possible_values": "the possible values",
             "value": "the value", "to_mutate": "to_mutate", "type_of_mutation": "the type of mutation",
             "type": "the type", "log": "the log scale"}


def _short(value: Any) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= 120 else text[:117] + "..."


def _diff_desc(old: Any, new: Any) -> list[tuple[Any, Any, Any]]:
    """``[(field, old, new)]`` of the top-level fields of two descriptions that differ."""
    if not isinstance(old, dict) or not isinstance(new, dict):
        return [] if old == new else [(None, old, new)]
    return [(k, old.get(k), new.get(k)) for k in sorted(set(old) | set(new), key=str) if old.get(k) != new.get(k)]


def _whole_problem_reasons(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What keeps ``old`` from being resumed as a whole: another format, or a problem that cannot be fingerprinted."""
    reasons = []
    if old.get("format") != new.get("format"):
        reasons.append(f"the run directory was made by an earlier version of the tuners (format {old.get('format')}, "
                       f"now {new.get('format')})")
    if old.get("unhashable"):
        reasons.append("the previous problem could not be fingerprinted (" + "; ".join(
            f"{k}: {v}" for k, v in old["unhashable"].items()) + "), so it is never resumed")
    if new.get("unhashable"):
        reasons.append("this problem cannot be fingerprinted (" + "; ".join(
            f"{k}: {v}" for k, v in new["unhashable"].items()) + "), so it is never resumed")
    return reasons


def _part_reasons(name: str, o: dict[str, Any] | None, n: dict[str, Any] | None) -> list[str]:
    """Sentences saying how the part ``name`` changed from ``o`` to ``n`` (either None: added or removed);
    none when its fingerprint is the same."""
    if o is not None and n is not None and o.get("fingerprint") == n.get("fingerprint"):
        return []
    is_param = name.startswith("param:")
    label = f"hyper-parameter {name[len('param:'):]}" if is_param else f"the {name.replace('_', ' ')}"
    if o is None:
        return [f"{label} was added"]
    if n is None:
        return [f"{label} was removed"]
    diffs = _diff_desc(o.get("description"), n.get("description"))
    reasons = [] if diffs else [f"{label} changed (in its code or in a value its description does not show)"]
    if is_param:
        for field, a, b in diffs:
            what = _HP_WORDS.get(field, field)
            reasons.append(f"{what} of {name[len('param:'):]} changed from {_short(a)} to {_short(b)}")
    elif diffs and diffs[0][0] is None:
        reasons.append(f"{label} changed from {_short(diffs[0][1])} to {_short(diffs[0][2])}")
    elif diffs:
        reasons.append(f"{label} changed (" + ", ".join(f"{field}: {_short(a)} -> {_short(b)}"
                                                     for field, a, b in diffs) + ")")
    return reasons


def explain_changes(old: dict[str, Any] | None, new: dict[str, Any]) -> list[str]:
    """Sentences saying which parts of the problem changed from ``old`` to ``new``.

    Args:
        old (dict, None): the ``problem.json`` found (None: none could be read).
        new (dict): this problem (:func:`problem_identity`'s result).

    Returns:
        list[str]: at least one sentence (parts that cannot be fingerprinted are named once, not compared).
    """
    if old is None:
        return ["the run directory has no readable problem.json (it was made by an earlier version, or damaged)"]
    reasons = _whole_problem_reasons(old, new)
    old_parts, new_parts = old.get("parts", {}), new.get("parts", {})
    for name in sorted(set(old_parts) | set(new_parts)):
        if name in old.get("unhashable", {}) or name in new.get("unhashable", {}):
            continue
        reasons += _part_reasons(name, old_parts.get(name), new_parts.get(name))
    return reasons or ["the problem's fingerprint changed"]


def mask_url(url: Any) -> str:
    """A storage URL with any password replaced by ``***``."""
    return re.sub(r"(://[^:/@]+:)[^@/]+@", r"\1***@", str(url))
