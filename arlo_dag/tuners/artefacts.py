"""What a tuning leaves behind besides its table: saved agents, ``summary.json``, the plots, the progress bar.

- agents: ``agents/trial_00017.pkl`` (Optuna) or ``agents/my_ddpg_Gen_3_Agent_2_trial_00017.pkl`` (genetic),
  every ``output_save_periodicity`` trials and at every new best (saved before the row naming them is
  written, so a row never names a missing file); ``best_agent.pkl`` at the end, learnt;
- ``summary.json``: the best trial, its params, the held-out re-evaluation, dates;
- :func:`draw_plots`: the one place where the end-of-tuning plots are drawn (the heatmap, and the
  run's report); with ``create_heatmap`` False the report leaves out its two fitted sections (the
  heatmap's CatBoost surrogate and the fANOVA importances, 0.4-3 s together), which
  ``write_report(run_dir)`` draws later for any run directory;
- :class:`TuningProgress`: the trial bar (tqdm), shown only with ``progress`` True and ``verbosity`` > 0.
"""

import json
import os
import re
from typing import Any

import cloudpickle
import numpy as np

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.tuners.heatmap import create_explanatory_heatmap
from arlo_dag.tuners.report import write_report

# ``tuner`` is a Tuner, typed Any: importing its class here would make an import cycle
__all__ = ["AGENTS_DIR", "heatmap_flag", "draw_heatmap", "save_pickle", "agent_file_name", "write_summary", "draw_plots", "TuningProgress"]

AGENTS_DIR = "agents"


def save_pickle(run_dir: str, name: str, obj: Any) -> str:
    """cloudpickle ``obj`` to ``run_dir/name`` atomically; return the path.

    Raises:
        OSError: the file cannot be written; pickling errors of ``obj``.
    """
    path = os.path.join(run_dir, name)
    tmp = path + ".tmp"
    with open(tmp, "wb") as fh:
        cloudpickle.dump(obj, fh)
    os.replace(tmp, path)
    return path


def agent_file_name(number: int, extra: dict[str, Any], block_name: str = "") -> str:
    """The path (under the run directory) of trial ``number``'s saved agent: ``agents/trial_00017.pkl``, or,
    for a trial with a generation and an agent index, ARLO's name for it with the trial number added:
    ``agents/my_ddpg_Gen_3_Agent_2_trial_00017.pkl`` (``block_name``: the tuned block's ``obj_name``, its
    characters other than letters, digits, ``-`` and ``.`` written ``_``), so that scripts which pick a
    tuning's agents by block name and ``Gen_<g>_`` (ARLO's plotting scripts) find them."""
    if extra.get("generation") is not None and extra.get("agent") is not None:
        stem = re.sub(r"[^A-Za-z0-9.-]", "_", str(block_name or "agent"))
        name = f"{stem}_Gen_{int(extra['generation'])}_Agent_{int(extra['agent'])}_trial_{number:05d}.pkl"
    else:
        name = f"trial_{number:05d}.pkl"
    return f"{AGENTS_DIR}/{name}"


def write_summary(run_dir: str, summary: dict[str, Any]) -> None:
    """Write ``summary`` to ``run_dir/summary.json`` atomically (values JSON cannot hold as their text)."""
    path = os.path.join(run_dir, "summary.json")
    with open(path + ".tmp", "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=2, default=str)
    os.replace(path + ".tmp", path)


def draw_plots(tuner: Any) -> dict[str, str]:
    """Draw the end-of-tuning plots of ``tuner`` in its run directory; never raises (they are extras).

    Returns:
        dict: ``{name: path}`` of the files written (``'heatmap'``).
    """
    files: dict[str, str] = {}
    if tuner.create_heatmap:
        try:
            path = tuner.create_explanatory_heatmap_hyperparameters()
            if path is not None:
                files["heatmap"] = path
        except Exception as exc:  # never lose the tuning for a plot
            tuner.logger.warning(f"the heatmap could not be drawn: {type(exc).__name__}: {exc}")
    try:  # the run's report (arlo_dag.tuners.report), from what the run directory now holds
        files["report"] = write_report(tuner.run_dir, plotly_js=tuner.plotly_js,
                                       heatmap=tuner.create_heatmap, importances=tuner.create_heatmap,
                                       seed=tuner.seeder, logger=tuner.logger)
    except Exception as exc:  # never lose the tuning for a plot
        tuner.logger.warning(f"the report could not be written: {type(exc).__name__}: {exc}")
    return files


def draw_heatmap(tuner: Any, grid_points: int = 20) -> str | None:
    """Draw ``heatmap_hyperparameters.html`` in ``tuner``'s run directory (see :mod:`arlo_dag.tuners.heatmap`):
    the table's flat names, the best trial's values; returns the file, or None when nothing could be drawn.

    Raises:
        ArloValueError: the tuner has no complete trial yet.
    """
    if tuner.best_trial is None:
        raise ArloValueError(f"Tuner '{tuner.obj_name}': no complete trial yet: call tune() before "
                             "create_explanatory_heatmap_hyperparameters().")
    flat = tuner.flat_names()
    tuned = {flat[k]: hp for k, hp in tuner.tuned_hyperparameters().items()}
    return create_explanatory_heatmap(tuner.trial_rows, tuned, tuner.ledger.params_of_row(tuner.best_trial),
                                      os.path.join(tuner.run_dir, "heatmap_hyperparameters.html"),
                                      title=f"{tuner.obj_name}: predicted {tuner.eval_metric.obj_name}",
                                      grid_points=grid_points, seed=tuner.seeder, logger=tuner.logger,
                                      plotly_js=tuner.plotly_js)


def heatmap_flag(obj_name: str, create_heatmap: bool | None, create_explanatory_heatmap: bool | None) -> bool:
    """``create_heatmap`` or its ARLO alias ``create_explanatory_heatmap`` (default True).

    Args:
        obj_name (str): the tuner's name, in messages.
        create_heatmap (bool, None), create_explanatory_heatmap (bool, None): the two flags (None: not given).

    Raises:
        ArloTypeError: a flag that is not a bool.
        ArloValueError: both given, with different values.
    """
    given = {name: value for name, value in (("create_heatmap", create_heatmap),
                                             ("create_explanatory_heatmap", create_explanatory_heatmap))
             if value is not None}
    for name, value in given.items():
        if not isinstance(value, (bool, np.bool_)):
            raise ArloTypeError(f"Tuner '{obj_name}': '{name}' must be a bool, got {value!r}.")
    if len(set(bool(v) for v in given.values())) > 1:
        raise ArloValueError(f"Tuner '{obj_name}': 'create_heatmap' ({create_heatmap!r}) and its ARLO alias "
                             f"'create_explanatory_heatmap' ({create_explanatory_heatmap!r}) disagree; give one.")
    return bool(next(iter(given.values()))) if given else True


class TuningProgress:
    """The trials bar of a tuning, started before the first trial so that its first rate is a real one.

    Args:
        enabled (bool): False shows nothing (``progress`` False or ``verbosity`` 0).
        total (int, None): the trials the search will reach; initial (int): trials already in the table.
        desc (str): the bar's label.
    """

    def __init__(self, enabled: bool, total: int | None, initial: int, desc: str) -> None:
        self.enabled = bool(enabled)
        self.bar: Any = None
        if self.enabled:
            from tqdm.auto import tqdm

            initial = min(initial, total) if total is not None else initial
            self.bar = tqdm(total=total, initial=initial, unit="trial", desc=desc, dynamic_ncols=True)

    def tick(self, best: float | None = None, last: float | None = None) -> None:
        """One more trial; ``best`` / ``last`` evaluations (None: not shown) go to the bar's postfix."""
        if self.bar is None:
            return
        self.bar.update(1)
        post: dict[str, str] = {}
        if best is not None:
            post["best"] = f"{best:.4g}"
        if last is not None:
            post["last"] = f"{last:.4g}"
        if post:
            self.bar.set_postfix(post)

    def close(self) -> None:
        """Close the bar (once; nothing happens after)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
