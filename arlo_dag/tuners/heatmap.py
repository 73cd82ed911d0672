"""The explanatory heatmap of the hyper-parameters (§25): a CatBoost surrogate of the trials.

A ``CatBoostRegressor`` is fitted on the complete trials (features: the tuned hyper-parameters,
categorical ones as CatBoost categorical features; target: the evaluation).  For every pair of
tuned numeric hyper-parameters a grid is predicted, the other hyper-parameters held at the best
trial's values; all pairs go to one interactive Plotly HTML file with a selector (a dropdown, after
https://plotly.com/python/custom-buttons/).
"""

import itertools

import numpy as np

from arlo_dag.units.hyperparameter import Categorical, Integer, Real

__all__ = ["create_explanatory_heatmap"]


def _grid(hp, n):
    low, high = hp.range_of_values
    if isinstance(hp, Integer):
        return np.unique(np.round(np.linspace(low, high, min(n, int(high - low) + 1))).astype(int))
    if getattr(hp, "log", False):
        return np.geomspace(low, high, n)
    return np.linspace(low, high, n)


def create_explanatory_heatmap(rows, tuned, best_params, path, title="", grid_points=20, seed=0, logger=None):
    """Fit the surrogate on ``rows`` and write the heatmap HTML to ``path``.

    Args:
        rows (list[dict]): trial table rows (``status``, ``eval_mean``, ``param:<key>`` columns).
        tuned (dict): ``{key: HyperParameter}`` of the tuned hyper-parameters.
        best_params (dict): ``{key: value}`` of the best trial.
        path (str): the HTML file to write.
        title (str, ''), grid_points (int, 20), seed (int, 0): plot title, grid size per axis, CatBoost seed.
        logger (Logger, None): where to say why nothing was drawn.

    Returns:
        str or None: ``path``, or None when fewer than 2 numeric tuned hyper-parameters or fewer than
        3 complete trials exist.
    """
    import pandas as pd
    import plotly.graph_objects as go
    from catboost import CatBoostRegressor

    numeric = [k for k, hp in tuned.items() if isinstance(hp, (Real, Integer))]
    categorical = [k for k, hp in tuned.items() if isinstance(hp, Categorical)]
    done = [r for r in rows if r.get("status") == "complete" and np.isfinite(r.get("eval_mean", np.nan))]
    if len(numeric) < 2 or len(done) < 3:
        if logger is not None:
            logger.info(f"no heatmap: it needs 2 numeric tuned hyper-parameters ({len(numeric)} here) and 3 complete "
                        f"trials ({len(done)} here).")
        return None
    features = numeric + categorical
    x = pd.DataFrame({k: [r.get(f"param:{k}") for r in done] for k in features})
    for k in numeric:
        x[k] = x[k].astype(float)
    for k in categorical:
        x[k] = x[k].astype(str)
    y = np.array([r["eval_mean"] for r in done], dtype=float)
    model = CatBoostRegressor(iterations=300, depth=4, learning_rate=0.1, random_seed=seed, verbose=False,
                              allow_writing_files=False, thread_count=1)
    model.fit(x, y, cat_features=categorical or None)

    pairs = list(itertools.combinations(numeric, 2))
    fig = go.Figure()
    for i, (a, b) in enumerate(pairs):
        ga, gb = _grid(tuned[a], grid_points), _grid(tuned[b], grid_points)
        aa, bb = np.meshgrid(ga, gb)
        grid = pd.DataFrame({k: [best_params.get(k)] * aa.size for k in features})
        for k in numeric:
            grid[k] = grid[k].astype(float)
        for k in categorical:
            grid[k] = grid[k].astype(str)
        grid[a], grid[b] = aa.ravel().astype(float), bb.ravel().astype(float)
        z = model.predict(grid).reshape(aa.shape)
        fig.add_trace(go.Heatmap(x=ga, y=gb, z=z, colorscale="Viridis", visible=(i == 0), name=f"{a} vs {b}",
                                 colorbar={"title": "predicted"},
                                 hovertemplate=f"{a}=%{{x}}<br>{b}=%{{y}}<br>predicted=%{{z:.4g}}<extra></extra>"))
    buttons = []
    for i, (a, b) in enumerate(pairs):
        visible = [j == i for j in range(len(pairs))]
        buttons.append({"label": f"{a} vs {b}", "method": "update",
                        "args": [{"visible": visible}, {"xaxis": {"title": {"text": a}},
                                                        "yaxis": {"title": {"text": b}}}]})
    a0, b0 = pairs[0]
    fig.update_layout(title={"text": title or "predicted evaluation"},
                      xaxis={"title": {"text": a0}}, yaxis={"title": {"text": b0}},
                      updatemenus=[{"buttons": buttons, "direction": "down", "showactive": True, "x": 0.0,
                                    "xanchor": "left", "y": 1.15, "yanchor": "top"}])
    fig.write_html(path, include_plotlyjs=True, full_html=True)
    return path
