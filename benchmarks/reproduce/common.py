"""Shared helpers of the reproduction scripts: statistics over seeds, the printed
comparison with a published figure, learning-curve HTML and the result files.

Every script writes under ``benchmarks/reproduce/out/`` (ignored by git): ``<row>.json`` (the
figures and the command), ``<row>_*.html`` (plotly; the HTML files share one ``plotly.min.js``
written beside them, not a copy embedded in each) and the store (``out/store``) that makes a
killed run, rerun, continue from its finished seeds.
"""

import json
import os
import shlex
import sys
import time

import numpy as np
from scipy import stats

__all__ = ["OUT_DIR", "Summary", "summarise", "print_comparison", "compare", "write_curves", "write_result",
           "finish", "out_path", "base_parser", "seed_range", "stage_status", "epoch_curve", "command_line",
           "seconds_since", "learn_curve", "arlo_lqg", "riccati_value", "riccati_start"]

OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")

# the repository root, so that a script importing this module (from its own folder) finds arlo_dag and stages
sys.path.insert(1, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))


def out_path(name):
    """``out/<name>``."""
    return os.path.join(OUT_DIR, name)


class Summary(dict):
    """The statistics of one figure over seeds: ``n``, ``mean``, ``std`` (ddof 1), ``se``,
    ``ci95`` (t-interval), ``values``."""


def summarise(values):
    """Mean, sample standard deviation, standard error and the 95 % t confidence interval of ``values``.

    With one value the spread is unknown: ``std``, ``se`` and the interval are NaN.
    """
    v = np.asarray(values, dtype=float)
    n = v.size
    mean = float(v.mean())
    if n < 2:
        return Summary(n=n, mean=mean, std=float("nan"), se=float("nan"), ci95=(float("nan"), float("nan")),
                       values=v.tolist())
    std = float(v.std(ddof=1))
    se = std / np.sqrt(n)
    half = float(stats.t.ppf(0.975, n - 1) * se)
    return Summary(n=n, mean=mean, std=std, se=float(se), ci95=(mean - half, mean + half), values=v.tolist())


def _reference_bounds(reference):
    if isinstance(reference, (tuple, list)):
        return float(reference[0]), float(reference[1])
    return float(reference), float(reference)


def difference_in_se(summary, reference):
    """``(ours - reference) / se`` (a range: to its nearest end, 0 inside it); NaN without a spread."""
    lo, hi = _reference_bounds(reference)
    gap = summary["mean"] - min(max(summary["mean"], lo), hi)
    se = summary["se"]
    return float(gap / se) if se and np.isfinite(se) and se > 0 else float("nan")


def print_comparison(label, summary, reference, reference_text, unit=""):
    """Print ours (mean ± std, 95 % CI, seeds) beside the published figure and the gap in standard errors."""
    lo, hi = summary["ci95"]
    gap = difference_in_se(summary, reference)
    inside = _reference_bounds(reference)
    covered = lo <= inside[1] and hi >= inside[0]
    print(f"{label}: ours {summary['mean']:.4g} ± {summary['std']:.3g}{unit} (95 % CI [{lo:.4g}, {hi:.4g}], "
          f"{summary['n']} seeds); reference {reference_text}; difference {gap:+.2f} SE; "
          f"CI {'overlaps' if covered else 'misses'} the reference", flush=True)
    print("    per seed: " + ", ".join(f"{x:.4g}" for x in summary["values"]), flush=True)
    return gap


def compare(label, per_seed, reference, reference_text, unit=""):
    """:func:`summarise` ``per_seed`` (``{seed: figure}``, in seed order) and :func:`print_comparison` it;
    returns ``(summary, difference in SE)``."""
    summary = summarise([per_seed[s] for s in sorted(per_seed)])
    return summary, print_comparison(label, summary, reference, reference_text, unit)


def write_curves(path, title, curves, y_title="evaluation", x_title="environment steps", reference=None,
                 reference_text=None):
    """One HTML file of learning curves: one line per seed, the mean over seeds, the reference.

    Args:
        path (str): the HTML file (its folder gets one shared ``plotly.min.js``).
        curves (dict): ``{seed: {x: y}}``.
        reference (float or (lo, hi), None): drawn as a horizontal line (a band for a range).
    """
    import plotly.graph_objects as go

    fig = go.Figure()
    for seed, curve in sorted(curves.items()):
        xs = sorted(curve)
        fig.add_trace(go.Scatter(x=xs, y=[curve[x] for x in xs], mode="lines", name=f"seed {seed}",
                                 opacity=0.45))
    common = sorted(set.intersection(*[set(c) for c in curves.values()])) if curves else []
    if common:
        fig.add_trace(go.Scatter(x=common, y=[float(np.mean([c[x] for c in curves.values()])) for x in common],
                                 mode="lines+markers", name="mean over seeds", line={"width": 3}))
    if reference is not None:
        lo, hi = _reference_bounds(reference)
        if lo == hi:
            fig.add_hline(y=lo, line_dash="dash", annotation_text=reference_text or "reference")
        else:
            fig.add_hrect(y0=lo, y1=hi, opacity=0.2, annotation_text=reference_text or "reference")
    fig.update_layout(title=title, xaxis_title=x_title, yaxis_title=y_title)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.write_html(path, include_plotlyjs="directory")
    return path


def write_result(row, payload):
    """Write ``out/<row>.json`` and return its path."""
    os.makedirs(OUT_DIR, exist_ok=True)
    path = os.path.join(OUT_DIR, f"{row}.json")
    with open(path, "w") as f:
        json.dump(payload, f, indent=2, default=float)
    return path


def finish(row, payload, *also):
    """:func:`write_result` and print ``wrote <json> [and <also>...]``; returns the JSON's path."""
    path = write_result(row, payload)
    print("wrote " + " and ".join((path, *also)))
    return path


def base_parser(description, seeds=3, options=()):
    """An argparse parser with ``--seeds N`` (seeds 0..N-1; ``--first-seed F``: F..F+N-1), ``--store DIR`` and
    ``options``, the script's own arguments, each ``(flag, {argparse keywords})``."""
    import argparse

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--seeds", type=int, default=seeds, help=f"number of seeds, 0..N-1 (default {seeds})")
    parser.add_argument("--first-seed", type=int, default=0, help="run seeds FIRST..FIRST+N-1 instead (default 0)")
    parser.add_argument("--store", default=os.path.join(OUT_DIR, "store"),
                        help="the arlo_dag store: finished seeds are served from it on a rerun")
    for flag, keywords in options:
        parser.add_argument(flag, **keywords)
    return parser


def seed_range(args):
    """The seeds that :func:`base_parser`'s ``--seeds`` and ``--first-seed`` ask for."""
    return range(args.first_seed, args.first_seed + args.seeds)


def stage_status(pipe):
    """The status of each stage of ``pipe``'s last run, ``/``-joined (``ran/served``...)."""
    return "/".join(r.status for r in pipe.last_run.records)


def epoch_curve(out):
    """``{step: mean evaluation}`` from an online training output's ``extras["dict_of_evals"]``."""
    return {int(s): float(np.mean(v)) for s, v in out.extras["dict_of_evals"].items()}


def learn_curve(pipe, env, store):
    """Learn the online pipeline ``pipe`` on ``env`` through ``store``; returns its output, its learning curve
    (:func:`epoch_curve`), the curve's last evaluation and the seconds it took."""
    start = time.perf_counter()
    out = pipe.learn(env=env, store=store, progress=False)
    curve = epoch_curve(out)
    return out, curve, curve[max(curve)], seconds_since(start)


def command_line():
    """The command that is running (for the result file and the README table)."""
    return "python " + " ".join(shlex.quote(a) for a in sys.argv)


def seconds_since(start):
    return round(time.perf_counter() - start, 1)


def arlo_lqg():
    """ARLO's LQG experiment: A = I2, B = [[1, 0, 0], [0, 0, 1]], Q = 0.7 I2, R = 0.3 I3, max_pos = max_action
    = 3.5, env_noise = controller_noise = 0.1 I, horizon 15, gamma 0.9."""
    from stages import LQG

    return LQG(obj_name="lqg", A=np.eye(2), B=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), Q=0.7 * np.eye(2),
               R=0.3 * np.eye(3), max_pos=3.5, max_action=3.5, env_noise=0.1 * np.eye(2),
               controller_noise=0.1 * np.eye(3), horizon=15, gamma=0.9, verbosity=0)


class _Gain:
    """The linear gain ``u = K x`` as a regressor (``predict``), for a Riccati controller's policy."""

    def __init__(self, K):
        self.K = np.asarray(K)

    def predict(self, x):
        x = np.asarray(x, dtype=float)
        return x @ self.K.T if x.ndim > 1 else self.K @ x


def riccati_value(env, metric):
    """``metric``'s evaluation of ``env``'s optimal (Riccati) linear controller ``env.get_optimal_K()``."""
    from mushroom_rl.policy import DeterministicPolicy

    from arlo_dag import BasePolicy, BlockOutput

    gain = _Gain(env.get_optimal_K())
    out = BlockOutput("riccati", env=env, policy=BasePolicy(DeterministicPolicy(gain), "generic_regressor", gain))
    return metric.evaluate(out)


def riccati_start(description, seeds, options, make_env, metric, where):
    """The start of a script measured against the Riccati optimum: its arguments (:func:`base_parser`'s with
    ``options``, parsed), its environment ``make_env()`` and ``metric``'s evaluation of that environment's
    Riccati controller (:func:`riccati_value`), printed as ``Riccati optimum <where>: <value>``.

    Returns:
        tuple: ``(args, env, optimum)``.
    """
    args = base_parser(description, seeds, options).parse_args()
    env = make_env()
    optimum = riccati_value(env, metric)
    print(f"Riccati optimum {where}: {optimum:.4f}", flush=True)
    return args, env, optimum
