"""Command-line overrides of what a pipeline file defines: ``run FILE --n-trials N --set fqi.n_estimators=30 ...``.

- Tuner flags (``--n-trials``, ``--sampler``, ``--n-seeds``, ``--study-name``, ``--storage``, ``--pruner``)
  set the attribute of the same name on the file's ``tuner``; a file without a tuner, or a tuner
  without that attribute (the genetic tuner has no ``n_trials``), is refused, naming the flag.
  ``--genetic-mode generational|steady_state`` sets the genetic tuner's ``mode``; ``--strategy
  sampler|hyperband`` the Optuna tuner's ``strategy``.
- ``--eval-episodes E`` sets ``n_episodes`` on the evaluation metric(s): the tuner's, or the
  pipelines' (and their blocks' metrics that have ``n_episodes``).
- ``--set NAME=VALUE`` gives the hyper-parameter ``NAME`` (its flat name ``<block obj_name>.<hp_name>``,
  as :meth:`RLPipeline.get_params` names it) a value; ``--set NAME=LOW:HIGH`` gives a numerical one
  a range and marks it tuned (``to_mutate``); ``--set NAME=[a, b]`` gives a categorical one its
  possible values, tuned.  ``--params FILE.yaml`` does the same from a YAML mapping (rl-zoo style)::

      fqi.n_estimators: 30            # flat names, or nested by block:
      fqi:
        n_iterations: 5:40            # a range (YAML reads 5:40 as text here, not as 340)
        min_samples_leaf: {value: 2, range: [1, 10]}

The overrides change the objects before anything runs, so the cache keys follow them.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import ArloValueError, PipelineFileError

if TYPE_CHECKING:
    import argparse

__all__ = ["TUNER_FLAGS", "PRUNERS", "apply_overrides", "parse_assignment", "load_params_file", "make_pruner"]

TUNER_FLAGS = ("n_trials", "sampler", "n_seeds", "study_name", "storage", "pruner", "genetic_mode", "strategy")
GENETIC_MODES = ("generational", "steady_state")  # arlo_dag.tuners.genetic.MODES (not imported: start-up time)
PRUNERS = ("none", "median", "halving", "hyperband")
_RANGE = re.compile(r"^\s*([-+]?[0-9.eE+-]+)\s*:\s*([-+]?[0-9.eE+-]+)\s*$")


def _flag(name):
    return "--" + name.replace("_", "-")


def make_pruner(name: str) -> Any:
    """The Optuna pruner for ``--pruner NAME`` ('none': ``NopPruner``, 'median', 'halving', 'hyperband').

    Raises:
        ArloValueError: an unknown name.
    """
    import optuna

    pruners = {"none": optuna.pruners.NopPruner, "median": optuna.pruners.MedianPruner,
               "halving": optuna.pruners.SuccessiveHalvingPruner, "hyperband": optuna.pruners.HyperbandPruner}
    if name not in pruners:
        raise ArloValueError(f"--pruner must be one of {PRUNERS}, got {name!r}.")
    return pruners[name]()


def _takes(obj, attr) -> bool:
    import inspect

    try:
        return attr in inspect.signature(type(obj).__init__).parameters
    except (TypeError, ValueError):
        return False


def _apply_tuner_flags(pf, args, notes):
    given: dict[str, Any] = {name: getattr(args, name, None) for name in TUNER_FLAGS}
    given = {k: v for k, v in given.items() if v is not None}
    if not given:
        return
    tuner = pf.tuner
    if tuner is None:
        flags = ", ".join(_flag(k) for k in given)
        raise PipelineFileError(f"{flags}: the pipeline file {pf.path!r} defines no 'tuner' (these flags set the "
                                "tuner's attributes).")
    kind = f"tuner '{tuner.obj_name}' ({type(tuner).__name__})"
    for name, value in given.items():
        if name in ("n_trials", "n_seeds") and value < 1:
            raise ArloValueError(f"{_flag(name)} must be >= 1, got {value}.")
        if name == "pruner":
            _apply_pruner(tuner, kind, value, notes)
            continue
        if name in _MODE_FLAGS:
            _apply_mode_flag(tuner, kind, name, value, notes)
            continue
        if name == "study_name":
            if not hasattr(tuner, "storage"):
                raise PipelineFileError(f"--study-name: the {kind} keeps no Optuna study of its own to name.")
            tuner.requested_study_name = value  # used by TunerOptuna when it names a new study
            notes.append(f"study name '{value}' (a run directory that already holds a study keeps that study's name)")
            continue
        if not hasattr(tuner, name):
            raise PipelineFileError(f"{_flag(name)}: the {kind} has no '{name}' to set.")
        setattr(tuner, name, value)
        notes.append(f"{kind}: {name} = {value!r}")


# the flags that pick how a tuner searches: flag -> (the member only that kind of tuner has, that kind, the member
# set, the values it takes or None when argparse already restricts them)
_MODE_FLAGS = {"genetic_mode": ("tuning_mode", "a genetic tuner", "mode", GENETIC_MODES),
               "strategy": ("eta", "an Optuna tuner", "strategy", None)}


def _apply_mode_flag(tuner, kind, name, value, notes):
    """``--genetic-mode`` / ``--strategy``: set the tuner's member, after checking the tuner is of the kind the
    flag is for (and, where listed, that ``value`` is one the member takes).

    Raises:
        PipelineFileError: the tuner is of another kind, or ``value`` is not one of the listed values.
    """
    marker, what, member, choices = _MODE_FLAGS[name]
    if not hasattr(tuner, marker) or (choices is not None and value not in choices):
        also = "" if choices is None else f", or {value!r} is not one of {choices}"
        raise PipelineFileError(f"{_flag(name)}: the {kind} is not {what}{also}.")
    setattr(tuner, member, value)
    notes.append(f"{kind}: {member} = {value!r}")


def _apply_pruner(tuner, kind, value, notes):
    if not (hasattr(tuner, "sampler") or _takes(tuner, "pruner")):
        raise PipelineFileError(f"--pruner: the {kind} takes no Optuna pruner.")
    pruner = None if value == "none" else make_pruner(value)  # None: no pruning (as TunerOptuna(pruner=None))
    label = "none" if pruner is None else type(pruner).__name__
    tuner.pruner = pruner
    if hasattr(tuner, "pruner_label"):
        tuner.pruner_label = label
    notes.append(f"{kind}: pruner = {label}")


def _targets(pf):
    """What the file tunes or runs: the tuner's block (or pipeline), then the file's pipelines."""
    return ([pf.tuner.block_to_opt] if pf.tuner is not None else []) + list(pf.pipelines.values())


def _metrics(pf):
    """The evaluation metrics of the file, the main ones first (distinct objects)."""
    main = ([pf.tuner.eval_metric] if pf.tuner is not None else []) + [p.eval_metric for p in pf.pipelines.values()]
    extra = []
    for target in _targets(pf):
        extra.append(getattr(target, "eval_metric", None))
        extra += [getattr(b, "eval_metric", None) for b in getattr(target, "list_of_block_objects", [])]
    seen, out = set(), []
    for m in main + extra:
        if m is not None and id(m) not in seen:
            seen.add(id(m))
            out.append((m, m in main))
    return out


def _apply_eval_episodes(pf, value, notes):
    if value is None:
        return
    if value < 1:
        raise ArloValueError(f"--eval-episodes must be >= 1, got {value}.")
    metrics = _metrics(pf)
    for metric, is_main in metrics:
        if is_main and not hasattr(metric, "n_episodes"):
            raise PipelineFileError(f"--eval-episodes: the metric '{metric.obj_name}' ({type(metric).__name__}) "
                                    "has no 'n_episodes'.")
    for metric, _ in metrics:
        if hasattr(metric, "n_episodes"):
            metric.n_episodes = int(value)
            notes.append(f"metric '{metric.obj_name}': n_episodes = {value}")


# -- hyper-parameters ----------------------------------------------------------------------------------------
def parse_assignment(text: str) -> tuple[str, str]:
    """``'fqi.n_estimators=30'`` -> ``('fqi.n_estimators', '30')``.

    Raises:
        ArloValueError: no ``=``, or an empty name.
    """
    name, sep, value = str(text).partition("=")
    if not sep or not name.strip():
        raise ArloValueError(f"--set {text!r}: expected NAME=VALUE (e.g. fqi.n_estimators=30 or "
                             "fqi.n_estimators=10:200).")
    return name.strip(), value.strip()


def _yaml_loader():
    import yaml

    class Loader(yaml.SafeLoader):
        """YAML 1.1 without sexagesimal ints: ``10:20`` stays text (a range), not 620."""

    int_tag = "tag:yaml.org,2002:int"
    Loader.yaml_implicit_resolvers = {k: [(tag, rx) for tag, rx in v if tag != int_tag]
                                      for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    Loader.add_implicit_resolver(int_tag, re.compile(r"^(?:[-+]?0b[0-1_]+|[-+]?0[0-7_]+|[-+]?(?:0|[1-9][0-9_]*)"
                                                     r"|[-+]?0x[0-9a-fA-F_]+)$"), list("-+0123456789"))
    return Loader


def _parse_text(text):
    import yaml

    try:
        return yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError:
        return text


def load_params_file(path: str) -> dict[str, Any]:
    """The ``{flat name: value}`` of a YAML params file (see the module docstring).

    Raises:
        PipelineFileError: a missing or unreadable file, or one that is not a mapping.
    """
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.load(fh, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except OSError as exc:
        raise PipelineFileError(f"--params: cannot read {path!r}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise PipelineFileError(f"--params: {path!r} is not valid YAML: {exc}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise PipelineFileError(f"--params: {path!r} must hold a mapping of hyper-parameter names to values.")
    flat = {}
    for key, value in data.items():
        if isinstance(value, dict) and not set(value) <= {"value", "range", "values"}:
            for sub, v in value.items():
                flat[f"{key}.{sub}"] = v
        else:
            flat[str(key)] = value
    return flat


def _spec(value):
    """``(value, range, values)`` asked by one setting (each None when not asked)."""
    if isinstance(value, dict):
        return value.get("value"), value.get("range"), value.get("values")
    match = _RANGE.match(value) if isinstance(value, str) else None
    if match:
        low, high = match.groups()
        return None, [float(low), float(high)], None
    if isinstance(value, list):
        return None, None, value
    return value, None, None


def _coerce(hp, value, name):
    from arlo_dag.units.hyperparameter import Categorical, Integer, Numerical

    if isinstance(hp, Numerical) and isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ArloValueError(f"--set {name}: {value!r} is not a number ({type(hp).__name__}).") from None
    if isinstance(hp, Integer) and isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(hp, Categorical) and hp.possible_values is not None and hp.index_of(value) is None:
        named = [v for v in hp.possible_values if getattr(v, "__name__", None) == value or repr(v) == value]
        if len(named) == 1:
            value = named[0]
    return value


def _apply_one(hp, name, raw, notes):
    from arlo_dag.units.hyperparameter import Categorical, Numerical

    value, rng, values = _spec(raw)
    hp = hp.with_value(hp.current_actual_value)  # a copy
    if rng is not None:
        if not isinstance(hp, Numerical):
            raise ArloValueError(f"--set {name}: a LOW:HIGH range needs an Integer or Real, not a {type(hp).__name__}"
                                 " (give a categorical its values as [a, b]).")
        low, high = (_coerce(hp, v, name) for v in rng)
        if low > high:
            raise ArloValueError(f"--set {name}: the range {low}:{high} is reversed.")
        hp.range_of_values = [hp._kind(low), hp._kind(high)]
        hp.to_mutate = True
        current = hp.current_actual_value
        if value is None and current is not None and not low <= current <= high:
            value = min(max(current, hp.range_of_values[0]), hp.range_of_values[1])
            notes.append(f"{name}: {current} lies outside {low}:{high}, its value becomes {value}")
        notes.append(f"{name}: range {hp.range_of_values}, tuned")
    if values is not None:
        if not isinstance(hp, Categorical):
            raise ArloValueError(f"--set {name}: a list of values needs a Categorical; give an "
                                 f"{type(hp).__name__} a range as LOW:HIGH.")
        hp.possible_values = [_coerce(hp, v, name) for v in values]
        hp.to_mutate = True
        if value is None and hp.index_of(hp.current_actual_value) is None:
            value = hp.possible_values[0]
        notes.append(f"{name}: values {hp.possible_values!r}, tuned")
    if value is not None:
        hp = hp.with_value(_coerce(hp, value, name))
        notes.append(f"{name} = {hp.current_actual_value!r}")
    else:
        hp._validate_value()
    return hp


def _flat_params(target):
    if hasattr(target, "list_of_block_objects"):
        return target.get_params()
    return {f"{target.obj_name}.{k}": hp for k, hp in (target.get_params() or {}).items()}


def _set_hyperparameters(target, settings, notes) -> None:
    """Apply ``{flat name: raw value}`` to a pipeline (or one block); names it lacks are skipped."""
    is_pipeline = hasattr(target, "list_of_block_objects")
    params = _flat_params(target)
    settings = {k: v for k, v in settings.items() if k in params}
    if not settings:
        return
    for name, raw in settings.items():
        owner = params[name].block_owner_flag
        params[name] = _apply_one(params[name], name, raw, notes)
        params[name].block_owner_flag = owner
    if is_pipeline:
        target.set_params(params)
    else:
        target.set_params({hp.hp_name: hp for hp in params.values()})


def apply_overrides(pf: Any, args: argparse.Namespace) -> list[str]:
    """Apply the command line's overrides to the loaded pipeline file ``pf``; return notes (one per change).

    Raises:
        PipelineFileError: a flag the file's objects cannot take (naming the flag).
        ArloValueError: a bad value, an unknown hyper-parameter name (the message lists the names).
    """
    notes: list[str] = []
    _apply_tuner_flags(pf, args, notes)
    _apply_eval_episodes(pf, getattr(args, "eval_episodes", None), notes)
    settings = {}
    if getattr(args, "params", None):
        settings.update(load_params_file(args.params))
    for text in getattr(args, "set", None) or []:
        name, value = parse_assignment(text)
        settings[name] = _parse_text(value) if value else value
    if settings:
        targets = _targets(pf)
        known = set().union(*(_flat_params(t) for t in targets)) if targets else set()
        unknown = sorted(set(settings) - known)
        if unknown:
            raise ArloValueError(f"--set/--params: no hyper-parameter named {unknown} in {pf.path!r}; the "
                                 f"hyper-parameters are {sorted(known)}.")
        for target in targets:
            _set_hyperparameters(target, settings, notes)
    if pf.tuner is not None:
        if getattr(args, "no_progress", False):
            pf.tuner.progress = False
        if getattr(args, "verbosity", None) is not None:
            pf.tuner.update_verbosity(args.verbosity)
    return notes
