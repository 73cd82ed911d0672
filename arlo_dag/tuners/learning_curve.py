"""An online block's learning curve (``dict_of_evals``) as points and as a page.

``dict_of_evals`` is ``{environment steps: [per-episode evaluations]}`` (one entry before learning
and one after each epoch, see ``stages/online/base.py``); keys read back from JSON are strings and
are taken as integers.  The page loads plotly.js from the shared ``plotly.min.js`` of its directory
(or a CDN), see :mod:`arlo_dag.tuners.plotly_page`.
"""

import math
from typing import Any

import numpy as np

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.tuners.plotly_page import check_plotly_js, figure_div, write_page

__all__ = ["learning_curve_points", "learning_curve_figure", "learning_curve_html", "find_dict_of_evals"]


def learning_curve_points(dict_of_evals: dict[Any, Any]) -> list[dict[str, Any]]:
    """The learning curve as JSON-able points, in step order.

    Args:
        dict_of_evals (dict): ``{steps: [per-episode evaluations]}`` (a single number counts as one episode).

    Returns:
        list[dict]: ``[{"steps", "mean", "std", "n_episodes", "evals"}]`` (``mean``/``std`` NaN-free floats,
        None for an entry without evaluations).

    Raises:
        ArloTypeError: ``dict_of_evals`` is not a dict, or a key is not a whole number of steps.
    """
    if not isinstance(dict_of_evals, dict):
        raise ArloTypeError(f"learning_curve_points(): 'dict_of_evals' must be a dict {{steps: [evaluations]}}, "
                            f"not {type(dict_of_evals).__name__}.")
    points: list[dict[str, Any]] = []
    for key, evals in dict_of_evals.items():
        try:
            steps = int(key)
        except (TypeError, ValueError):
            raise ArloTypeError(f"learning_curve_points(): the key {key!r} of 'dict_of_evals' is not a number of "
                                "environment steps.") from None
        values = [float(v) for v in np.ravel(np.asarray(evals, dtype=float))]
        finite = [v for v in values if math.isfinite(v)]
        points.append({"steps": steps, "mean": float(np.mean(finite)) if finite else None,
                       "std": float(np.std(finite)) if finite else None, "n_episodes": len(values),
                       "evals": [v if math.isfinite(v) else None for v in values]})
    return sorted(points, key=lambda p: p["steps"])


def learning_curve_figure(dict_of_evals: dict[Any, Any], title: str = "Learning curve") -> Any:
    """A Plotly figure of the curve: the mean, a mean ± std band, and every episode's evaluation.

    Args:
        dict_of_evals (dict): ``{steps: [per-episode evaluations]}``.
        title (str, 'Learning curve'): the figure's title.

    Returns:
        plotly.graph_objects.Figure: the figure.

    Raises:
        ArloValueError: ``dict_of_evals`` holds no evaluation.
        ArloTypeError: ``dict_of_evals`` is not ``{steps: evaluations}``.
    """
    import plotly.graph_objects as go

    points = [p for p in learning_curve_points(dict_of_evals) if p["mean"] is not None]
    if not points:
        raise ArloValueError("learning curve: 'dict_of_evals' holds no evaluation (was the block's eval_metric "
                             "one that can score an epoch's policy?).")
    steps = [p["steps"] for p in points]
    means = np.array([p["mean"] for p in points])
    stds = np.array([p["std"] for p in points])
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=steps + steps[::-1], y=list(means + stds) + list((means - stds)[::-1]),
                             fill="toself", line={"width": 0}, name="mean ± std", opacity=0.3, hoverinfo="skip"))
    fig.add_trace(go.Scatter(x=[p["steps"] for p in points for v in p["evals"] if v is not None],
                             y=[v for p in points for v in p["evals"] if v is not None], mode="markers",
                             name="episodes", marker={"size": 4, "color": "grey"}, opacity=0.5))
    fig.add_trace(go.Scatter(x=steps, y=means.tolist(), mode="lines+markers", name="mean"))
    fig.update_layout(title={"text": title}, xaxis_title="environment steps", yaxis_title="evaluation")
    return fig


def learning_curve_html(dict_of_evals: dict[Any, Any], path: str, title: str = "Learning curve",
                        plotly_js: str = "file") -> str:
    """Write the learning curve page to ``path`` (``plotly.min.js`` beside it for ``plotly_js='file'``).

    Args:
        dict_of_evals (dict): ``{steps: [per-episode evaluations]}``.
        path (str): the HTML file.
        title (str, 'Learning curve').
        plotly_js (str, 'file'): ``'file'`` or ``'cdn'``.

    Returns:
        str: ``path``.

    Raises:
        ArloValueError: no evaluation in ``dict_of_evals``, or a bad ``plotly_js``.
        ArloTypeError: ``dict_of_evals`` is not ``{steps: evaluations}``.
    """
    check_plotly_js(plotly_js, "learning_curve_html")
    fig = learning_curve_figure(dict_of_evals, title=title)
    return write_page(path, title, [figure_div(fig, "learning-curve")], plotly_js=plotly_js)


def find_dict_of_evals(agent: Any) -> dict[Any, Any] | None:
    """The learning curve an agent holds: its ``dict_of_evals`` (an online block's, after ``learn()``), else
    the last non-empty one among a pipeline's blocks; None when there is none."""
    evals = getattr(agent, "dict_of_evals", None)
    if isinstance(evals, dict) and evals:
        return evals
    for block in reversed(list(getattr(agent, "list_of_block_objects", None) or [])):
        evals = getattr(block, "dict_of_evals", None)
        if isinstance(evals, dict) and evals:
            return evals
    return None
