"""A report per run: report.html next to the trial table, plotly.js shared, the learning curve
of an online run, and the pages checked in a real headless browser (Debian's chromium)."""

import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from arlo_dag import (
    ArloTypeError,
    ArloValueError,
    BlockOutput,
    Capabilities,
    Categorical,
    Integer,
    LoadSameEnv,
    Real,
    TunerGenetic,
    TunerOptuna,
    stage,
)
from arlo_dag.blocks.kinds import ModelGeneration
from arlo_dag.tuners.learning_curve import learning_curve_html, learning_curve_points
from arlo_dag.tuners.plotly_page import PLOTLY_JS_FILE, write_page
from arlo_dag.tuners.plots import importance_figure
from arlo_dag.tuners.report import write_report
from pipelines.tune_problems import car_on_hill_env


# -- a cheap "online" block: its score depends only on its hyper-parameters, its learning curve too -----------
@stage(version="1")
def _curve_stage(params, data, env, seed):
    score = -(float(params["k"]) - 6.0) ** 2 - 4.0 * (params["x"] - 0.3) ** 2 + (1.0 if params["c"] == "b" else 0.0)
    curve = {10 * i: [score * i / 3 + 0.1 * j for j in range(3)] for i in range(4)}  # steps: per-episode evals
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env,
                       extras={"score": score, "dict_of_evals": curve})


class _CurveBlock(ModelGeneration):
    capabilities = Capabilities(online=True, offline=True)
    stage_function = staticmethod(_curve_stage)

    def default_algo_params(self):
        return {"k": Integer(hp_name="k", current_actual_value=2, range_of_values=[1, 9], to_mutate=True, obj_name="k"),
                "x": Real(hp_name="x", current_actual_value=0.5, range_of_values=[0.0, 1.0], to_mutate=True,
                          obj_name="x"),
                "c": Categorical(hp_name="c", current_actual_value="a", possible_values=["a", "b"], to_mutate=True,
                                 obj_name="c")}

    def take_output(self, output):  # as an online block does (stages/online/base.py)
        self.dict_of_evals = dict(output.extras["dict_of_evals"])


from tests.helpers.score_toys import ScoreMetric as _ScoreMetric  # noqa: E402


def _tune(cls, run_dir, **kw):
    metric = _ScoreMetric(obj_name="score")
    tuner = cls(block_to_opt=_CurveBlock(eval_metric=metric, obj_name="curve"), eval_metric=metric,
                input_loader=LoadSameEnv("e"), obj_name="rep", run_dir=str(run_dir), progress=False, verbosity=0,
                n_seeds=2, n_holdout_seeds=2, **kw)
    tuner.tune(env=car_on_hill_env(), store=False)
    return tuner


@pytest.fixture(scope="module")
def optuna_run(tmp_path_factory):
    return _tune(TunerOptuna, tmp_path_factory.mktemp("report") / "optuna", n_trials=8, sampler="RANDOM").run_dir


SECTIONS = ("Optimisation history", "Parameter importances", "Parallel coordinates", "Hyper-parameter heatmap",
            "Learning curve of the best trial", "Held-out re-evaluation")


def _plot_ids(page):
    return [f'id="plot-{"-".join(s.lower().split())}"' for s in SECTIONS]


# -- the report a tuning writes ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_tuning_writes_its_report_next_to_its_table(optuna_run):
    report = os.path.join(optuna_run, "report.html")
    assert os.path.exists(os.path.join(optuna_run, "trials.parquet")) and os.path.exists(report)
    page = open(report, encoding="utf-8").read()
    for section, plot_id in zip(SECTIONS, _plot_ids(page)):
        assert f"<h2>{section}</h2>" in page and plot_id in page, section
    # plotly.js is loaded from the one shared file of the run directory, not embedded
    assert f'<script src="{PLOTLY_JS_FILE}"' in page and "plotly.js v" not in page
    assert os.path.getsize(report) < 300_000 < os.path.getsize(os.path.join(optuna_run, PLOTLY_JS_FILE))
    heatmap = os.path.join(optuna_run, "heatmap_hyperparameters.html")
    assert f'<script src="{PLOTLY_JS_FILE}"' in open(heatmap).read() and os.path.getsize(heatmap) < 300_000
    summary = json.load(open(os.path.join(optuna_run, "summary.json")))
    assert f"trial {summary['best_trial']}" in page  # the best trial is named (history, learning curve)
    assert f"on {len(summary['holdout']['per_seed_evals'])} seed(s)" in page  # held-out spread


@pytest.mark.slow
def test_write_report_draws_an_old_run_directory_again(optuna_run, tmp_path):
    old = str(tmp_path / "old")
    shutil.copytree(optuna_run, old)
    for name in ("report.html", PLOTLY_JS_FILE, "heatmap_hyperparameters.html"):
        os.remove(os.path.join(old, name))
    path = write_report(old)
    assert path == os.path.join(os.path.abspath(old), "report.html")
    page = open(path, encoding="utf-8").read()
    assert all(plot_id in page for plot_id in _plot_ids(page))
    assert os.path.exists(os.path.join(old, PLOTLY_JS_FILE))
    cdn = write_report(old, path=str(tmp_path / "cdn.html"), plotly_js="cdn", heatmap=False)
    text = open(cdn).read()
    assert 'src="https://cdn.plot.ly/plotly-' in text and PLOTLY_JS_FILE not in text
    assert "Hyper-parameter heatmap" not in text
    assert not (tmp_path / PLOTLY_JS_FILE).exists()


def test_an_unfinished_run_gets_a_report_too(optuna_run, tmp_path):
    half = str(tmp_path / "half")
    shutil.copytree(optuna_run, half)
    os.remove(os.path.join(half, "summary.json"))  # killed before the end: no summary, no best agent
    os.remove(os.path.join(half, "best_agent.pkl"))
    page = open(write_report(half, heatmap=False), encoding="utf-8").read()
    assert "unfinished (no summary.json yet)" in page and 'id="plot-optimisation-history"' in page
    assert "holds no dict_of_evals" in page and "trial agents are saved unlearnt" in page
    assert "no held-out re-evaluation (n_holdout_seeds=0)" in page


def test_report_arguments_are_checked(optuna_run, tmp_path):
    with pytest.raises(ArloValueError, match="plotly_js"):
        write_report(optuna_run, plotly_js="inline")
    with pytest.raises(ArloValueError, match="grid_points"):
        write_report(optuna_run, grid_points=1)
    with pytest.raises(ArloValueError, match="not a directory"):
        write_report(str(tmp_path / "nowhere"))


class _FixedEstimatorsBlock(_CurveBlock):
    def default_algo_params(self):  # a tuned axis that cannot move: n_estimators is 10 in every trial
        return {**super().default_algo_params(),
                "n_estimators": Integer(hp_name="n_estimators", current_actual_value=10, range_of_values=[10, 10],
                                        to_mutate=True, obj_name="n_estimators")}


@pytest.mark.slow
def test_a_genetic_run_notes_the_axis_that_never_varied(tmp_path):
    metric = _ScoreMetric(obj_name="score")
    tuner = TunerGenetic(block_to_opt=_FixedEstimatorsBlock(eval_metric=metric, obj_name="curve"), eval_metric=metric,
                         input_loader=LoadSameEnv("e"), obj_name="gen", run_dir=str(tmp_path / "gen"), progress=False,
                         verbosity=0, n_holdout_seeds=0, n_generations=2, n_agents=4)
    tuner.tune(env=car_on_hill_env(), store=False)
    page = open(os.path.join(tuner.run_dir, "report.html"), encoding="utf-8").read()
    assert 'id="plot-hyper-parameter-heatmap"' in page and re.search(r"k vs (curve\.)?x", page)
    assert re.search(r"&#x27;(curve\.)?n_estimators&#x27; took one value in every complete trial \(10\)", page)
    assert "n_estimators vs" not in page and "vs n_estimators" not in page
    assert '"colorbar":{"title":{"text":"generation"}}' in page  # the history is coloured by generation
    assert "no held-out re-evaluation (n_holdout_seeds=0)" in page


def test_few_trials_give_a_note_instead_of_importances():
    from arlo_dag.tuners.param_space import ParamSpec

    rows = [{"trial": i, "status": "complete", "eval_mean": float(i), "param:a": i / 10} for i in range(3)]
    fig, notes = importance_figure(rows, {"a": ParamSpec("real", 0.0, 1.0)})
    assert fig is None and "5 complete trials (3 here)" in notes[0]
    fig, notes = importance_figure(rows * 2, {"a": ParamSpec("real", 0.0, 1.0)})
    assert fig is not None and notes == [] and fig.data[0].y == ("a",)


def test_history_and_parallel_coordinates_from_rows():
    from arlo_dag.tuners.param_space import ParamSpec
    from arlo_dag.tuners.plots import history_figure, parallel_figure

    rows = [{"trial": 3, "status": "complete", "eval_mean": 1.0, "param:lr": 0.01, "param:net": "small"},
            {"trial": 0, "status": "complete", "eval_mean": 3.0, "param:lr": 0.1, "param:net": "big"},
            {"trial": 1, "status": "pruned", "eval_mean": -2.0, "param:lr": 1.0, "param:net": "big"},
            {"trial": 2, "status": "failed", "eval_mean": float("nan"), "param:lr": 0.5, "param:net": "small"},
            {"trial": 4, "status": "complete", "eval_mean": 2.0, "param:lr": 0.001, "param:net": "small"}]
    fig, notes = history_figure(rows, "minimize", "loss", best_trial=3)
    by_name = {t.name: t for t in fig.data}
    assert by_name["complete trial"].x == (0, 3, 4)  # in trial order
    assert by_name["best so far"].y == (3.0, 1.0, 1.0)  # minimised
    assert by_name["pruned trial (last report)"].x == (1,) and by_name["best trial"].x == (3,)
    assert notes == ["1 trial(s) pruned.", "1 trial(s) failed: 2 (see the 'error' column of trials.csv)."]
    space = {"lr": ParamSpec("real", 1e-4, 1.0, log=True), "net": ParamSpec("categorical", choices=("small", "big"))}
    fig, _ = parallel_figure(rows, space, "loss")
    dims = fig.data[0].dimensions
    assert [d.label for d in dims] == ["log10(lr)", "net", "loss"]
    assert np.allclose(dims[0].values, [-2.0, -1.0, -3.0]) and dims[1].ticktext == ("small", "big")
    assert dims[1].values == (0, 1, 0)


# -- an online run's learning curve -----------------------------------------------------------------------------
def test_learning_curve_points_and_page(tmp_path):
    evals = {"20": [1.0, 3.0], 0: [0.0], 10: np.array([1.0, 1.0, 4.0])}  # keys as read back from JSON too
    points = learning_curve_points(evals)
    assert [p["steps"] for p in points] == [0, 10, 20]
    assert points[2] == {"steps": 20, "mean": 2.0, "std": 1.0, "n_episodes": 2, "evals": [1.0, 3.0]}
    json.dumps(points)  # JSON-able, for results.json
    path = learning_curve_html(evals, str(tmp_path / "curve.html"))
    assert f'<script src="{PLOTLY_JS_FILE}"' in open(path).read() and (tmp_path / PLOTLY_JS_FILE).exists()
    with pytest.raises(ArloValueError, match="no evaluation"):
        learning_curve_html({}, str(tmp_path / "empty.html"))
    with pytest.raises(ArloTypeError, match="dict_of_evals"):
        learning_curve_points([1, 2])
    with pytest.raises(ArloTypeError, match="'late'"):
        learning_curve_points({"late": [1.0]})


# -- the pages in a real headless browser -----------------------------------------------------------------------
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install -y "
                                                             "chromium; .ci/run installs it)")


def _render(path, tmp_path):
    """Load ``path`` in headless chromium; return (the DOM after its scripts ran, chromium's console log)."""
    cmd = [CHROMIUM, "--headless", "--disable-gpu", "--no-sandbox", "--enable-logging=stderr", "--v=0",
           f"--user-data-dir={tmp_path / 'chromium-profile'}", "--virtual-time-budget=5000", "--dump-dom",
           "file://" + os.path.abspath(path)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout, done.stderr


def _page_errors(dom, log):
    """The page's script errors: what its own error catcher recorded, and chromium's 'Uncaught' console lines."""
    errors = [line for line in log.splitlines() if "CONSOLE" in line and "Uncaught" in line]
    if 'data-script-errors="0"' not in dom:
        errors.append("the page recorded script errors (or its error catcher did not run): "
                      + dom[dom.find('id="arlo-script-errors"'):][:500])
    return errors


def _check_rendered(path, tmp_path, n_plots):
    dom, log = _render(path, tmp_path)
    assert _page_errors(dom, log) == []
    assert dom.count('<div class="plot-container') >= n_plots, path  # plotly drew every figure
    assert dom.count('class="main-svg"') >= n_plots
    return dom


@pytest.mark.slow
@pytest.mark.browser
@needs_chromium
def test_the_pages_load_without_script_errors_and_show_their_plots(optuna_run, tmp_path):
    _check_rendered(os.path.join(optuna_run, "report.html"), tmp_path, len(SECTIONS))
    _check_rendered(os.path.join(optuna_run, "heatmap_hyperparameters.html"), tmp_path, 1)
    curve = learning_curve_html({0: [0.0, 1.0], 10: [2.0, 3.0]}, str(tmp_path / "curve.html"))
    _check_rendered(curve, tmp_path, 1)


@pytest.mark.slow
@pytest.mark.browser
@needs_chromium
def test_the_browser_check_fails_on_a_script_error_or_a_missing_plotly(optuna_run, tmp_path):
    page = tmp_path / "broken.html"
    write_page(str(page), "broken", ['<div id="x"></div><script>Plotly.newPlot("x", [{"y": [1, 2]}]);'
                                     'undefinedFunction();</script>'])
    dom, log = _render(str(page), tmp_path)
    errors = _page_errors(dom, log)
    assert any("undefinedFunction" in e for e in errors), errors
    assert dom.count('<div class="plot-container') == 1  # the plot before the error was still drawn
    lost = tmp_path / "lost"
    lost.mkdir()
    shutil.copy(os.path.join(optuna_run, "report.html"), lost / "report.html")  # no plotly.min.js beside it
    dom, log = _render(str(lost / "report.html"), tmp_path)
    assert "could not load" in dom and "Plotly is not defined" in " ".join(_page_errors(dom, log))
    assert '<div class="plot-container' not in dom


# -- the command line: an online run's learning curve in results.json -------------------------------------------
_ONLINE_FILE = '''
from arlo_dag import BlockOutput, Capabilities, OnlineRLPipeline, stage
from arlo_dag.blocks.kinds import ModelGeneration
from pipelines.tune_problems import car_on_hill_env
from tests.helpers.score_toys import ScoreMetric


@stage(version="1")
def _curve(params, data, env, seed):
    return BlockOutput(obj_name=params["block_obj_name"], env=env,
                       extras={"score": 2.0, "dict_of_evals": {0: [0.0, 0.5], 10: [1.0, 1.5], 20: [2.0, 2.0]}})


class Curve(ModelGeneration):
    capabilities = Capabilities(online=True, offline=False)
    stage_function = staticmethod(_curve)

    def default_algo_params(self):
        return {}


metric = ScoreMetric(obj_name="score")  # reads extras["score"]
pipeline = OnlineRLPipeline(list_of_block_objects=[Curve(eval_metric=metric, obj_name="curve")], eval_metric=metric,
                            obj_name="online")
env = car_on_hill_env()
'''


def test_an_online_run_writes_its_learning_curve_into_results_json(tmp_path):
    from arlo_dag.app.cli import main

    (tmp_path / "online.py").write_text(_ONLINE_FILE)
    run_dir = tmp_path / "run"
    assert main(["run", str(tmp_path / "online.py"), "--run-dir", str(run_dir), "--cache-dir", str(tmp_path / "c"),
                 "--no-progress"]) == 0
    (entry,) = json.load(open(run_dir / "results.json"))["runs"]
    curve = entry["learning_curve"]
    assert [p["steps"] for p in curve["points"]] == [0, 10, 20]
    assert [p["mean"] for p in curve["points"]] == [0.25, 1.25, 2.0]
    page = open(curve["html"]).read()
    assert os.path.dirname(os.path.abspath(curve["html"])) == str(run_dir)
    assert f'<script src="{PLOTLY_JS_FILE}"' in page and (run_dir / PLOTLY_JS_FILE).exists()
