"""The explanatory heatmap of the hyper-parameters (drawn at the end of a tuning): a CatBoost surrogate of the trials.

A ``CatBoostRegressor`` is fitted on the complete trials (features: the tuned hyper-parameters that
took more than one value, categorical ones as CatBoost categorical features; target: the
evaluation).  For every pair of those numeric hyper-parameters a grid is predicted, the others held
at the best trial's values, and the trials are drawn over it (the best one as a red star); all pairs
go to one Plotly figure with a selector (a dropdown, after https://plotly.com/python/custom-buttons/).
A hyper-parameter that never varied (in a genetic run ``n_estimators`` can be 10 in every trial) is
left out, and the page says so.  The page loads plotly.js from the shared ``plotly.min.js`` of its
directory (or a CDN), see :mod:`arlo_dag.tuners.plotly_page`.
"""

import itertools
from typing import Any

import numpy as np

from arlo_dag.tuners.param_space import PARAM, space_of, varying_keys
from arlo_dag.tuners.plotly_page import check_plotly_js, figure_div, note_html, write_page

__all__ = ["create_explanatory_heatmap", "heatmap_figure", "complete_rows"]

MIN_TRIALS = 3


def complete_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of complete trials with a finite ``eval_mean``."""
    out = []
    for r in rows:
        value = r.get("eval_mean")
        if r.get("status") == "complete" and isinstance(value, (int, float)) and np.isfinite(value):
            out.append(r)
    return out


def _frame(rows_or_grid: dict[str, Any], numeric: list[str], categorical: list[str]) -> Any:
    import pandas as pd

    x = pd.DataFrame({k: rows_or_grid[k] for k in numeric + categorical})
    for k in numeric:
        x[k] = x[k].astype(float)
    for k in categorical:
        x[k] = x[k].astype(str)
    return x


def heatmap_figure(rows: list[dict[str, Any]], space: dict[str, Any], best_params: dict[str, Any], title: str = "",
                   grid_points: int = 20, seed: int = 0) -> tuple[Any, list[str]]:
    """The heatmap figure of the trials ``rows`` over ``space`` and the notes that go with it.

    Args:
        rows (list[dict]): trial table rows (``status``, ``eval_mean``, ``trial``, ``param:<key>``).
        space (dict): ``{key: ParamSpec}`` (see :mod:`arlo_dag.tuners.param_space`) or ``{key: HyperParameter}``.
        best_params (dict): ``{key: value}`` of the best trial.
        title (str, ''), grid_points (int, 20), seed (int, 0): plot title, grid size per axis, CatBoost seed.

    Returns:
        tuple: ``(figure or None, [notes])``: None with a note saying why when fewer than 2 numeric
        hyper-parameters varied or fewer than 3 trials are complete.
    """
    import plotly.graph_objects as go
    from catboost import CatBoostRegressor

    space = space_of(space)
    done = complete_rows(rows)
    varying, constant = varying_keys(space, done)
    notes = [f"'{k}' took one value in every complete trial ({constant[k]!r}): left out of the heatmap."
             for k in space if k in constant and len(done) > 1]
    numeric = [k for k in varying if space[k].numeric]
    categorical = [k for k in varying if not space[k].numeric]
    if len(numeric) < 2 or len(done) < MIN_TRIALS:
        notes.append(f"no heatmap: it needs 2 numeric tuned hyper-parameters that varied ({len(numeric)} here) "
                     f"and {MIN_TRIALS} complete trials ({len(done)} here).")
        return None, notes
    x = _frame({k: [r.get(PARAM + k) for r in done] for k in numeric + categorical}, numeric, categorical)
    y = np.array([r["eval_mean"] for r in done], dtype=float)
    model = CatBoostRegressor(iterations=300, depth=4, learning_rate=0.1, random_seed=int(seed), verbose=False,
                              allow_writing_files=False, thread_count=1)
    model.fit(x, y, cat_features=categorical or None)

    pairs = list(itertools.combinations(numeric, 2))
    fig = go.Figure()
    hover_trial = [f"trial {r.get('trial')}: {r['eval_mean']:.4g}" for r in done]
    for i, (a, b) in enumerate(pairs):
        ga, gb = space[a].grid(grid_points), space[b].grid(grid_points)
        aa, bb = np.meshgrid(ga, gb)
        grid = {k: [best_params.get(k)] * aa.size for k in numeric + categorical}
        grid[a], grid[b] = aa.ravel(), bb.ravel()
        z = model.predict(_frame(grid, numeric, categorical)).reshape(aa.shape)
        first = i == 0
        fig.add_trace(go.Heatmap(x=ga, y=gb, z=z, colorscale="Viridis", visible=first, name=f"{a} vs {b}",
                                 colorbar={"title": {"text": "predicted"}},
                                 hovertemplate=f"{a}=%{{x}}<br>{b}=%{{y}}<br>predicted=%{{z:.4g}}<extra></extra>"))
        fig.add_trace(go.Scatter(x=[r.get(PARAM + a) for r in done], y=[r.get(PARAM + b) for r in done],
                                 mode="markers", visible=first, name="trials", text=hover_trial,
                                 marker={"color": "white", "size": 8, "line": {"color": "black", "width": 1}},
                                 hovertemplate="%{text}<br>" + f"{a}=%{{x}}<br>{b}=%{{y}}<extra></extra>"))
        fig.add_trace(go.Scatter(x=[best_params.get(a)], y=[best_params.get(b)], mode="markers", visible=first,
                                 name="best trial", marker={"color": "red", "size": 16, "symbol": "star",
                                                            "line": {"color": "black", "width": 1}},
                                 hovertemplate=f"best<br>{a}=%{{x}}<br>{b}=%{{y}}<extra></extra>"))
    buttons: list[dict[str, Any]] = []
    for i, (a, b) in enumerate(pairs):
        visible = [j // 3 == i for j in range(3 * len(pairs))]
        buttons.append({"label": f"{a} vs {b}", "method": "update",
                        "args": [{"visible": visible}, {"xaxis.title.text": a, "yaxis.title.text": b,
                                                        "xaxis.type": "log" if space[a].log else "linear",
                                                        "yaxis.type": "log" if space[b].log else "linear"}]})
    a0, b0 = pairs[0]
    fig.update_layout(title={"text": title or "predicted evaluation"},
                      xaxis={"title": {"text": a0}, "type": "log" if space[a0].log else "linear"},
                      yaxis={"title": {"text": b0}, "type": "log" if space[b0].log else "linear"},
                      legend={"orientation": "h", "y": -0.15},
                      updatemenus=[{"buttons": buttons, "direction": "down", "showactive": True, "x": 0.0,
                                    "xanchor": "left", "y": 1.15, "yanchor": "top"}])
    if categorical:
        notes.append("categorical hyper-parameters held at the best trial's values: "
                     + ", ".join(f"{k}={best_params.get(k)!r}" for k in categorical) + ".")
    return fig, notes


def create_explanatory_heatmap(rows: list[dict[str, Any]], tuned: dict[str, Any], best_params: dict[str, Any], path: str,
                               title: str = "", grid_points: int = 20, seed: int = 0, logger: Any = None,
                               plotly_js: str = "file") -> str | None:
    """Fit the surrogate on ``rows`` and write the heatmap page to ``path``.

    Args:
        rows (list[dict]): trial table rows (``status``, ``eval_mean``, ``param:<key>`` columns).
        tuned (dict): ``{key: HyperParameter}`` (or ``{key: ParamSpec}``) of the tuned hyper-parameters.
        best_params (dict): ``{key: value}`` of the best trial.
        path (str): the HTML file to write.
        title (str, ''), grid_points (int, 20), seed (int, 0): plot title, grid size per axis, CatBoost seed.
        logger (Logger, None): where to say why nothing was drawn.
        plotly_js (str, 'file'): ``'file'`` (one ``plotly.min.js`` shared by the pages of the directory) or ``'cdn'``.

    Returns:
        str or None: ``path``, or None when fewer than 2 numeric tuned hyper-parameters varied or fewer
        than 3 complete trials exist.

    Raises:
        ArloValueError: a bad ``plotly_js``.
    """
    check_plotly_js(plotly_js, "create_explanatory_heatmap")
    fig, notes = heatmap_figure(rows, tuned, best_params, title=title, grid_points=grid_points, seed=seed)
    if fig is None:
        if logger is not None:
            logger.info(notes[-1])
        return None
    write_page(path, title or "hyper-parameter heatmap", [figure_div(fig, "heatmap"), *map(note_html, notes)],
               plotly_js=plotly_js)
    return path
