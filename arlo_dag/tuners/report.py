"""A tuning's report: ``report.html`` in its run directory, from what the directory holds.

:func:`write_report` reads the run directory back (:func:`~arlo_dag.tuners.results.load_tuning`:
``trials.*``, ``summary.json``, ``problem.json``, ``best_agent.pkl``) and writes one page with

- a summary (tuner, trials complete / pruned / failed, the best trial, its params and scores; with several
  seeds, the interquartile mean and its 95 % bootstrap interval: :mod:`arlo_dag.tuners.spreads`);
- the optimisation history (every trial, the best so far, the best trial);
- the parameter importances (Optuna's fANOVA, with at least 5 complete trials; else a note);
- parallel coordinates of the complete trials;
- the hyper-parameter heatmap (a CatBoost surrogate, the trials and the best one drawn over it;
  hyper-parameters that never varied left out, with a note);
- the best trial's learning curve when the best agent is an online block (its ``dict_of_evals``);
- the held-out re-evaluation of the best configuration with its spread (``n_holdout_seeds``);
- the best configuration's performance profile across seeds (the fraction of runs above each score).

Every tuner writes it at the end of ``tune()``; ``write_report(run_dir)`` draws it again for any
run directory, an old one included.  Plotly comes from one ``plotly.min.js`` in the run directory
(shared with ``heatmap_hyperparameters.html``) or from a CDN (``plotly_js='cdn'``).
"""

import html
import math
import os
from collections.abc import Callable
from typing import Any

from arlo_dag.core.errors import ArloValueError
from arlo_dag.tuners.heatmap import complete_rows, heatmap_figure
from arlo_dag.tuners.learning_curve import find_dict_of_evals, learning_curve_figure
from arlo_dag.tuners.param_space import PARAM, space_of_problem
from arlo_dag.tuners.plotly_page import check_plotly_js, figure_div, note_html, write_page
from arlo_dag.tuners.plots import (
    history_figure,
    holdout_figure,
    importance_figure,
    parallel_figure,
    per_seed,
    performance_profile_figure,
)
from arlo_dag.tuners.results import TuningRun, load_tuning
from arlo_dag.tuners.spreads import iqm_with_ci

__all__ = ["REPORT_FILE", "write_report"]

REPORT_FILE = "report.html"


def _desc(problem: dict[str, Any], part: str, field: str, default: Any = None) -> Any:
    return (((problem.get("parts") or {}).get(part) or {}).get("description") or {}).get(field, default)


def _clean(row: dict[str, Any]) -> dict[str, Any]:
    """A table row with pandas' NaN for a missing value turned into None."""
    return {k: (None if isinstance(v, float) and math.isnan(v) and k != "eval_mean" else v) for k, v in row.items()}


def _best_row(rows: list[dict[str, Any]], summary: dict[str, Any], direction: str) -> dict[str, Any] | None:
    number = summary.get("best_trial")
    for r in rows:
        if number is not None and r.get("trial") == number:
            return r
    done = complete_rows(rows)
    if not done:
        return None
    pick = max if direction == "maximize" else min
    return pick(done, key=lambda r: r["eval_mean"])


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _summary_table(run: TuningRun, rows: list[dict[str, Any]], best: dict[str, Any] | None, direction: str,
                   metric_name: str) -> str:
    s = run.summary
    counts = {k: sum(r.get("status") == k for r in rows) for k in ("complete", "pruned")}
    items = [("tuner", s.get("tuner") or (run.problem.get("parts", {}).get("sampler", {}).get("description") or {})
              .get("tuner")),
             ("name", s.get("obj_name") or run.problem.get("obj_name")), ("metric", f"{metric_name} ({direction})"),
             ("trials", f"{len(rows)}: {counts['complete']} complete, {counts['pruned']} pruned, "
                        f"{len(rows) - counts['complete'] - counts['pruned']} failed")]
    if best is not None:
        params = {k[len(PARAM):]: v for k, v in best.items() if k.startswith(PARAM)}
        spread = per_seed(best.get("per_seed_evals"))
        items += [("best trial", best.get("trial")),
                  ("best score (tuning)", f"{_fmt(best.get('eval_mean'))} ± {_fmt(best.get('eval_std'))} over "
                                          f"{len(spread) or best.get('n_seeds')} seed(s)"),
                  ("best params", ", ".join(f"{k}={v!r}" for k, v in params.items()))]
        if len(spread) > 1:
            items.append(("best score, IQM over the tuning seeds", _iqm_text(spread)))
    holdout = s.get("holdout")
    if holdout and per_seed(holdout.get("per_seed_evals")):
        items.append(("held-out score", f"{_fmt(holdout.get('eval_mean'))} ± {_fmt(holdout.get('eval_std'))} on "
                                        f"{len(per_seed(holdout['per_seed_evals']))} seed(s)"))
        if len(per_seed(holdout["per_seed_evals"])) > 1:
            items.append(("held-out score, IQM", _iqm_text(per_seed(holdout["per_seed_evals"]))))
    for key in ("tuning_seconds", "created", "last_resumed", "finished"):
        if s.get(key) is not None:
            items.append((key.replace("_", " "), _fmt(s[key])))
    if not s:
        items.append(("state", "unfinished (no summary.json yet)"))
    body = "".join(f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(str(v))}</td></tr>" for k, v in items)
    return f'<table class="kv">{body}</table>'


def _iqm_text(values: list[float]) -> str:
    """``'IQM 0.41, 95 % CI [0.38, 0.44] (percentile bootstrap, 5 seeds)'`` of per-seed scores."""
    spread = iqm_with_ci(values)
    return (f"IQM {_fmt(spread['iqm'])}, {spread['confidence']:.0%} CI [{_fmt(spread['ci_low'])}, "
            f"{_fmt(spread['ci_high'])}] ({spread['method']}, {spread['n']} seeds)")


def _links(run_dir: str, path: str) -> str:
    names = [n for n in ("heatmap_hyperparameters.html", "trials.csv", "trials.parquet", "summary.json",
                         "problem.json", "optuna_journal.log", "best_agent.pkl") if os.path.exists(os.path.join(run_dir, n))]
    rel = os.path.relpath(run_dir, os.path.dirname(os.path.abspath(path)))
    links = ", ".join(f'<a href="{html.escape(os.path.join(rel, n))}">{html.escape(n)}</a>' for n in names)
    return f"<p>files: {links}</p>" if links else ""


def _best_learning_curve(run: TuningRun, best: dict[str, Any] | None) -> tuple[dict[Any, Any] | None, str | None]:
    """``(dict_of_evals or None, note)`` of the best configuration: ``summary.json``'s, else the best
    agent's (``best_agent.pkl``, else the best trial's saved agent)."""
    stored = run.summary.get("best_learning_curve")
    if isinstance(stored, dict) and stored:
        return stored, None
    if isinstance(stored, list) and stored:
        return {p["steps"]: p["evals"] for p in stored}, None
    try:
        if run.best_agent_path is not None:
            agent, which = run.load_best_agent(), "the best agent (best_agent.pkl)"
        elif best is not None and int(best["trial"]) in run.agent_paths():
            agent = run.load_agent(best["trial"])
            which = f"trial {best['trial']}'s saved agent (trial agents are saved unlearnt; no best_agent.pkl yet)"
        else:
            return None, "no learning curve: no best_agent.pkl (the tuning has not finished)."
    except Exception as exc:  # an old pickle whose classes moved: the rest of the report still stands
        return None, f"no learning curve: the best agent could not be loaded ({type(exc).__name__}: {exc})."
    evals = find_dict_of_evals(agent)
    if evals is None:
        return None, f"no learning curve: {which} holds no dict_of_evals (only a learnt online block has one)."
    return evals, None


def _section(parts: list[str], title: str, build: Callable[[], tuple[Any, list[str]]], logger: Any) -> bool:
    parts.append(f"<h2>{html.escape(title)}</h2>")
    try:
        fig, notes = build()
    except Exception as exc:  # one plot that fails must not lose the others
        fig, notes = None, [f"could not be drawn: {type(exc).__name__}: {exc}"]
        if logger is not None:
            logger.warning(f"report: {title} could not be drawn: {type(exc).__name__}: {exc}")
    if fig is not None:
        parts.append(figure_div(fig, "plot-" + "-".join(title.lower().split())))
    parts.extend(note_html(n) for n in notes)
    return fig is not None


def write_report(run_dir: str, path: str | os.PathLike[str] | None = None, plotly_js: str = "file", heatmap: bool = True,
                 grid_points: int = 20, seed: int | None = None, logger: Any = None, importances: bool = True) -> str:
    """Write the report page of the tuning in ``run_dir`` (see the module).

    Args:
        run_dir (str): a tuner's run directory.
        path (str, None): the page (default ``<run_dir>/report.html``).
        plotly_js (str, 'file'): ``'file'``: load Plotly from ``plotly.min.js`` beside the page (written
            once, from the installed plotly package; opens offline), or ``'cdn'``: from cdn.plot.ly.
        heatmap (bool, True): draw the heatmap section (a CatBoost fit).
        grid_points (int, 20): the heatmap's grid size per axis.
        seed (int, None): the heatmap's CatBoost seed (default the tuner's ``seeder`` from ``problem.json``).
        logger (Logger, None): told about a section that could not be drawn.
        importances (bool, True): draw the parameter importances section (Optuna's fANOVA: a random
            forest fitted to the trials, 0.4-3 s); a tuner passes its ``create_heatmap``.

    Returns:
        str: the page written.

    Raises:
        ArloValueError: ``run_dir`` is not a tuner's run directory, or a bad ``plotly_js`` / ``grid_points``.
    """
    check_plotly_js(plotly_js)
    if isinstance(grid_points, bool) or not isinstance(grid_points, int) or grid_points < 2:
        raise ArloValueError(f"write_report(): 'grid_points' must be an int >= 2, not {grid_points!r}.")
    run = load_tuning(run_dir)
    path = os.path.join(run.run_dir, REPORT_FILE) if path is None else os.fspath(path)
    rows = [_clean(r) for r in run.records()]
    direction = run.summary.get("direction") or "maximize"
    metric_name = _desc(run.problem, "metric", "obj_name") or "evaluation"
    space = space_of_problem(run.problem, rows)
    best = _best_row(rows, run.summary, direction)
    best_params = {k[len(PARAM):]: v for k, v in (best or {}).items() if k.startswith(PARAM)}
    if seed is None:
        seed = _desc(run.problem, "seeds", "seeder", 0) or 0
    name = run.summary.get("obj_name") or run.problem.get("obj_name") or os.path.basename(run.run_dir)
    parts = [f"<h1>Tuning report: {html.escape(str(name))}</h1>", _summary_table(run, rows, best, direction, metric_name),
             _links(run.run_dir, path)]
    best_number = None if best is None else best.get("trial")
    _section(parts, "Optimisation history", lambda: history_figure(rows, direction, metric_name, best_number), logger)
    if importances:
        _section(parts, "Parameter importances", lambda: importance_figure(rows, space, direction, seed=int(seed)),
                 logger)
    _section(parts, "Parallel coordinates", lambda: parallel_figure(rows, space, metric_name), logger)
    if heatmap:
        _section(parts, "Hyper-parameter heatmap", lambda: heatmap_figure(
            rows, space, best_params, title=f"predicted {metric_name}", grid_points=grid_points, seed=int(seed)),
            logger)

    def curve():
        evals, note = _best_learning_curve(run, best)
        if evals is None:
            return None, [note]
        return learning_curve_figure(evals, title=f"learning curve of the best configuration (trial {best_number})"), []

    _section(parts, "Learning curve of the best trial", curve, logger)
    _section(parts, "Held-out re-evaluation", lambda: holdout_figure(run.summary.get("holdout"), best), logger)
    _section(parts, "Performance profile across seeds",
             lambda: performance_profile_figure(run.summary.get("holdout"), best), logger)
    return write_page(path, f"tuning report: {name}", parts, plotly_js=plotly_js)
