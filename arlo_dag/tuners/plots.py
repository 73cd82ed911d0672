"""The figures of a tuning report, each drawn from the trial table alone.

Every function takes trial rows (dicts with ``trial``, ``status``, ``eval_mean``, ``param:<key>``,
and ``generation`` for the genetic tuner) and returns ``(figure or None, [notes])``: a figure that
cannot be drawn comes back as None with a note saying why.
"""

import json
import math
from typing import Any

import numpy as np

from arlo_dag.tuners.heatmap import complete_rows
from arlo_dag.tuners.param_space import PARAM, ParamSpec, varying_keys

# a figure (a plotly Figure, or None when it cannot be drawn) and the notes that go with it
FigureAndNotes = tuple[Any, list[str]]

__all__ = ["MIN_IMPORTANCE_TRIALS", "per_seed", "history_figure", "importance_figure", "parallel_figure",
           "holdout_figure"]

MIN_IMPORTANCE_TRIALS = 5


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        and math.isfinite(value)


def per_seed(value: Any) -> list[float]:
    """A row's per-seed evaluations (a list, or the JSON text older tables store) as a list of floats."""
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError:
            return []
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return []
    return [float(v) for v in np.ravel(np.asarray(value, dtype=float))]


def history_figure(rows: list[dict[str, Any]], direction: str = "maximize", metric_name: str = "evaluation",
                   best_trial: int | None = None) -> FigureAndNotes:
    """Each trial's score against its number, the best so far as a step line, the best trial as a star;
    pruned trials (with a score) as grey crosses, failed trials named in a note.

    Args:
        rows (list[dict]): the trial rows.
        direction (str, 'maximize'): or 'minimize': what the best so far is.
        metric_name (str, 'evaluation'): the y axis' title.
        best_trial (int, None): the trial drawn as the best one.
    """
    import plotly.graph_objects as go

    rows = sorted(rows, key=lambda r: int(r.get("trial", 0)))
    done = complete_rows(rows)
    notes: list[str] = []
    if not done:
        return None, ["no optimisation history: no trial completed."]
    fig = go.Figure()
    generation = [r.get("generation") for r in done]
    genetic = all(_finite(g) for g in generation)
    marker: dict[str, Any] = {"size": 8}
    if genetic:
        marker.update(color=generation, colorscale="Viridis", showscale=True, colorbar={"title": {"text": "generation"}})
    fig.add_trace(go.Scatter(x=[r["trial"] for r in done], y=[r["eval_mean"] for r in done], mode="markers",
                             name="complete trial", marker=marker,
                             text=[f"trial {r['trial']}" + (f", generation {r.get('generation')}" if genetic else "")
                                   for r in done], hovertemplate="%{text}<br>%{y:.6g}<extra></extra>"))
    better = max if direction == "maximize" else min
    xs, ys, best = [], [], None
    for r in done:
        best = r["eval_mean"] if best is None else better(best, r["eval_mean"])
        xs.append(r["trial"])
        ys.append(best)
    fig.add_trace(go.Scatter(x=xs, y=ys, mode="lines", line={"shape": "hv", "color": "firebrick"},
                             name="best so far"))
    pruned = [r for r in rows if r.get("status") == "pruned" and _finite(r.get("eval_mean"))]
    if pruned:
        fig.add_trace(go.Scatter(x=[r["trial"] for r in pruned], y=[r["eval_mean"] for r in pruned], mode="markers",
                                 name="pruned trial (last report)", marker={"symbol": "x", "color": "grey", "size": 8}))
    chosen = [r for r in done if best_trial is not None and r["trial"] == best_trial]
    if chosen:
        fig.add_trace(go.Scatter(x=[chosen[0]["trial"]], y=[chosen[0]["eval_mean"]], mode="markers", name="best trial",
                                 marker={"symbol": "star", "color": "red", "size": 16,
                                         "line": {"color": "black", "width": 1}}))
    failed = [r["trial"] for r in rows if r.get("status") not in ("complete", "pruned")]
    n_pruned = sum(r.get("status") == "pruned" for r in rows)
    if n_pruned:
        notes.append(f"{n_pruned} trial(s) pruned.")
    if failed:
        notes.append(f"{len(failed)} trial(s) failed: {', '.join(map(str, failed[:20]))}"
                     + (" ..." if len(failed) > 20 else "") + " (see the 'error' column of trials.csv).")
    fig.update_layout(title={"text": f"optimisation history ({direction})"}, xaxis_title="trial",
                      yaxis_title=metric_name, legend={"orientation": "h", "y": -0.2})
    return fig, notes


def _distributions(space: dict[str, ParamSpec], keys: list[str], done: list[dict[str, Any]]) -> dict[str, Any]:
    import optuna

    out = {}
    for key in keys:
        spec = space[key]
        seen: list[Any] = [r.get(PARAM + key) for r in done]
        if spec.numeric:
            low = min([spec.low, *map(float, seen)]) if spec.low is not None else min(map(float, seen))
            high = max([spec.high, *map(float, seen)]) if spec.high is not None else max(map(float, seen))
            if spec.kind == "int":
                out[key] = optuna.distributions.IntDistribution(int(math.floor(low)), int(math.ceil(high)),
                                                                log=spec.log and low >= 1)
            else:
                out[key] = optuna.distributions.FloatDistribution(low, high, log=spec.log and low > 0)
        else:
            choices = list(dict.fromkeys([*(spec.choices or ()), *seen]))
            out[key] = optuna.distributions.CategoricalDistribution([_choice(c) for c in choices])
    return out


def _choice(value: Any) -> Any:
    return value if value is None or isinstance(value, (bool, int, float, str)) else str(value)


def importance_figure(rows: list[dict[str, Any]], space: dict[str, ParamSpec], direction: str = "maximize",
                      min_trials: int = MIN_IMPORTANCE_TRIALS, seed: int = 0) -> FigureAndNotes:
    """Optuna's fANOVA importances (``optuna.importance``) of the tuned hyper-parameters that varied,
    from the complete trials (at least ``min_trials`` of them, default 5; ``seed``, default 0, seeds the
    fANOVA forest; ``direction``, default 'maximize', is the study's)."""
    import optuna
    import plotly.graph_objects as go

    done: list[Any] = complete_rows(rows)  # rows of JSON values: their cells are Any
    varying, _ = varying_keys(space, done)
    if len(done) < min_trials or not varying:
        return None, [f"no parameter importances: they need {min_trials} complete trials ({len(done)} here) and a "
                      f"tuned hyper-parameter that varied ({len(varying)} here)."]
    dists = _distributions(space, varying, done)
    old = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.create_study(direction=direction)
        for r in done:
            params = {k: (_choice(r.get(PARAM + k)) if not space[k].numeric else
                          int(r.get(PARAM + k)) if space[k].kind == "int" else float(r.get(PARAM + k)))
                      for k in varying}
            study.add_trial(optuna.trial.create_trial(params=params, distributions=dists, value=float(r["eval_mean"])))
        importances = optuna.importance.get_param_importances(
            study, evaluator=optuna.importance.FanovaImportanceEvaluator(seed=int(seed)))
    finally:
        optuna.logging.set_verbosity(old)
    keys = sorted(importances, key=importances.get)
    fig = go.Figure(go.Bar(x=[importances[k] for k in keys], y=keys, orientation="h",
                           hovertemplate="%{y}: %{x:.3f}<extra></extra>"))
    fig.update_layout(title={"text": f"parameter importances (fANOVA, {len(done)} complete trials)"},
                      xaxis_title="importance", height=max(300, 60 + 40 * len(keys)))
    return fig, []


def parallel_figure(rows: list[dict[str, Any]], space: dict[str, ParamSpec],
                    metric_name: str = "evaluation") -> FigureAndNotes:
    """Parallel coordinates of the complete trials: one axis per tuned hyper-parameter that varied (log10
    of a log-scale one; categoricals by their values), and the score (``metric_name``, default
    'evaluation'), coloured by the score."""
    import plotly.graph_objects as go

    done: list[Any] = complete_rows(rows)  # rows of JSON values: their cells are Any
    varying, _ = varying_keys(space, done)
    if len(done) < 2 or not varying:
        return None, [f"no parallel coordinates: they need 2 complete trials ({len(done)} here) and a tuned "
                      f"hyper-parameter that varied ({len(varying)} here)."]
    dims: list[dict[str, Any]] = []
    for key in varying:
        spec, values = space[key], [r.get(PARAM + key) for r in done]
        if spec.numeric:
            values = [float(v) for v in values]
            if spec.log and min(values) > 0:
                dims.append({"label": f"log10({key})", "values": np.log10(values).tolist()})
            else:
                dims.append({"label": key, "values": values})
        else:
            labels = list(dict.fromkeys([*(spec.choices or ()), *values]))
            text = [str(v) for v in labels]
            dims.append({"label": key, "values": [labels.index(v) for v in values],
                         "tickvals": list(range(len(labels))), "ticktext": text})
    scores = [float(r["eval_mean"]) for r in done]
    dims.append({"label": metric_name, "values": scores})
    fig = go.Figure(go.Parcoords(line={"color": scores, "colorscale": "Viridis", "showscale": True}, dimensions=dims))
    fig.update_layout(title={"text": "parallel coordinates (complete trials)"})
    return fig, []


def holdout_figure(holdout: dict[str, Any] | None, best_row: dict[str, Any] | None = None) -> FigureAndNotes:
    """The best configuration's scores on its tuning seeds (``best_row``'s, default none) beside its
    re-evaluation on the held-out seeds (``summary.json``'s ``holdout``), as box plots with every seed's score."""
    import plotly.graph_objects as go

    if not holdout or not per_seed(holdout.get("per_seed_evals")):
        why = "n_holdout_seeds=0" if not holdout else "every held-out evaluation failed"
        return None, [f"no held-out re-evaluation ({why})."]
    held = per_seed(holdout["per_seed_evals"])
    fig = go.Figure()
    tuning = per_seed(best_row.get("per_seed_evals")) if best_row else []
    if tuning:
        fig.add_trace(go.Box(y=tuning, name=f"tuning seeds (trial {(best_row or {}).get('trial')})", boxpoints="all",
                             jitter=0.3, boxmean="sd"))
    fig.add_trace(go.Box(y=held, name="held-out seeds", boxpoints="all", jitter=0.3, boxmean="sd"))
    fig.update_layout(title={"text": "the best configuration re-evaluated on held-out seeds"}, yaxis_title="evaluation",
                      showlegend=False)
    notes = [f"held-out: {holdout.get('eval_mean', float(np.mean(held))):.6g} ± {holdout.get('eval_std', 0.0):.3g} "
             f"(std) on {len(held)} seed(s)"
             + (f", {holdout['n_failed']} failed" if holdout.get("n_failed") else "")
             + (f"; tuning: {holdout['tuning_eval_mean']:.6g}" if _finite(holdout.get("tuning_eval_mean")) else "")
             + "."]
    return fig, notes


def performance_profile_figure(holdout: dict[str, Any] | None,
                               best_row: dict[str, Any] | None = None) -> FigureAndNotes:
    """The best configuration's performance profile across seeds (Agarwal et al. 2021): for each score
    ``tau``, the fraction of its runs (tuning seeds, and held-out seeds apart) that score above ``tau``,
    beside each set's IQM; drawn from two seeds up."""
    import plotly.graph_objects as go

    from arlo_dag.tuners.spreads import iqm_with_ci

    best_row = best_row or {}
    sets = [(f"tuning seeds (trial {best_row.get('trial')})", per_seed(best_row.get("per_seed_evals"))),
            ("held-out seeds", per_seed((holdout or {}).get("per_seed_evals")))]
    sets = [(name, sorted(v)) for name, v in sets if len(v) > 1]
    if not sets:
        return None, ["a performance profile needs a configuration evaluated on two seeds or more (n_seeds, "
                      "n_holdout_seeds)."]
    scores = sorted({s for _, v in sets for s in v})
    taus = np.linspace(scores[0], scores[-1], 200) if scores[-1] > scores[0] else np.array(scores)
    fig, notes = go.Figure(), []
    for name, values in sets:
        runs = np.asarray(values)
        fig.add_trace(go.Scatter(x=taus, y=[float(np.mean(runs > t)) for t in taus], mode="lines", name=name,
                                 line={"shape": "hv"}))
        spread = iqm_with_ci(values)
        notes.append(f"{name}: IQM {spread['iqm']:.6g}, {spread['confidence']:.0%} CI [{spread['ci_low']:.6g}, "
                     f"{spread['ci_high']:.6g}] over {spread['n']} runs.")
    fig.update_layout(title={"text": "performance profile of the best configuration across seeds"},
                      xaxis_title="score τ", yaxis_title="fraction of runs with score > τ", yaxis_range=[0, 1.05])
    return fig, notes
