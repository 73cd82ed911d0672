"""The command line: overrides of a pipeline file's tuner, metric and hyper-parameters; lazy start-up."""

import os
import subprocess
import sys

import pandas as pd
import pytest

from arlo_dag.app.cli import build_parser
from arlo_dag.app.overrides import apply_overrides, load_params_file
from arlo_dag.app.pipeline_file import PipelineFile
from arlo_dag.core.errors import ArloValueError, PipelineFileError
from tests.helpers.tuner_files import tuner_file

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HEAVY = ("torch", "mushroom_rl", "dask", "distributed", "optuna", "plotly", "matplotlib", "sklearn")


def _run(*argv, cwd=ROOT, timeout=300):
    env = {**os.environ, "PYTHONPATH": ROOT, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout)


# -- lazy names and start-up ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_every_public_name_imports_and_the_package_loads_nothing_heavy():
    code = ("import sys, arlo_dag\n"
            f"heavy = [m for m in {HEAVY!r} if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "for name in arlo_dag.__all__:\n"
            "    exec(f'from arlo_dag import {name}')\n"
            "assert set(arlo_dag.__all__) <= set(dir(arlo_dag))\n"
            "from arlo_dag.blocks import metrics\n"
            "from arlo_dag.units import input_loaders\n"
            "from arlo_dag.tuners import automatic\n"
            "import arlo_dag.tuners as tuners\n"
            "import warnings\n"
            "warnings.simplefilter('ignore', DeprecationWarning)  # the names moved to arlo_dag.tuners and the like\n"
            "for mod in (metrics, input_loaders, automatic, tuners):\n"
            "    missing = set(mod.__all__) - set(arlo_dag.__all__) - set(arlo_dag._MOVED)\n"
            "    assert not missing, (mod.__name__, missing)\n"
            "    for n in mod.__all__:\n"
            "        assert getattr(arlo_dag, n) is getattr(mod, n), n\n"
            "assert arlo_dag.metrics is metrics and arlo_dag.TunerOptuna is tuners.TunerOptuna\n"
            "print('ok', len(arlo_dag.__all__))\n")
    out = _run("-c", code)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("ok")


def test_unknown_name_is_an_attribute_error():
    import arlo_dag

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        arlo_dag.nope  # noqa: B018


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["cache", "ls", "--cache-dir", "CACHE"],
                                  ["run", "--help"]])
def test_help_version_and_cache_ls_import_nothing_heavy(tmp_path, argv):
    argv = [str(tmp_path / "c") if a == "CACHE" else a for a in argv]
    code = ("import sys\nfrom arlo_dag.app.cli import main\n"
            f"try:\n    rc = main({argv!r})\nexcept SystemExit as e:\n    rc = e.code\n"
            f"heavy = [m for m in {HEAVY!r} if m in sys.modules]\n"
            "print('HEAVY', heavy, 'RC', rc)\n")
    out = _run("-c", code)
    assert "HEAVY [] RC 0" in out.stdout, out.stdout[-500:] + out.stderr[-2000:]


def test_version_flag():
    import arlo_dag

    out = _run("-m", "arlo_dag", "--version")
    assert out.returncode == 0 and out.stdout.strip() == f"arlo_dag {arlo_dag.__version__}"


# -- overrides, in process ---------------------------------------------------------------------------------------
def _args(*argv):
    return build_parser().parse_args(["run", "f.py", *argv])


def _pipeline_file(small_pipeline):
    return PipelineFile(path="f.py", module=None, pipelines={"pipe": small_pipeline(n_samples=50)})


def _tuner_file(kind="optuna"):
    from arlo_dag import LoadSameEnv, TunerGenetic, TunerOptuna
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

    metric = car_on_hill_metric(3)
    pipe = tunable_offline_pipeline(metric, n_samples=200, n_iterations=(3, 2, 4), n_estimators=(3, 2, 5))
    common = dict(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="t",
                  n_holdout_seeds=0, verbosity=3, create_heatmap=False)
    tuner = TunerOptuna(n_trials=9, **common) if kind == "optuna" else TunerGenetic(n_agents=2, n_generations=1,
                                                                                    **common)
    return PipelineFile(path="t.py", module=None, env=car_on_hill_env(), tuner=tuner)


def test_tuner_flags_set_the_tuner_and_metric():
    pf = _tuner_file()
    notes = apply_overrides(pf, _args("--n-trials", "3", "--sampler", "RANDOM", "--n-seeds", "2",
                                      "--eval-episodes", "4", "--study-name", "mine", "--storage", "sqlite",
                                      "--pruner", "median", "--no-progress", "--verbosity", "0"))
    t = pf.tuner
    assert (t.n_trials, t.sampler, t.n_seeds, t.storage) == (3, "RANDOM", 2, "sqlite")
    assert t.requested_study_name == "mine"
    assert type(t.pruner).__name__ == "MedianPruner"
    assert t.eval_metric.n_episodes == 4 and t.block_to_opt.eval_metric.n_episodes == 4
    assert t.progress is False and t.verbosity == 0
    assert any("pruner" in n for n in notes)
    apply_overrides(pf, _args("--pruner", "none"))
    assert t.pruner is None and t.verbosity == 1  # the command line's default verbosity reaches the tuner too
    notes = apply_overrides(pf, _args("--strategy", "hyperband"))
    assert t.strategy == "hyperband" and any("strategy = 'hyperband'" in n for n in notes)


def test_a_flag_the_file_cannot_take_is_refused(small_pipeline):
    with pytest.raises(PipelineFileError, match="--n-trials.*defines no 'tuner'"):
        apply_overrides(_pipeline_file(small_pipeline), _args("--n-trials", "3"))
    genetic = _tuner_file("genetic")
    with pytest.raises(PipelineFileError, match="--n-trials.*TunerGenetic.*no 'n_trials'"):
        apply_overrides(genetic, _args("--n-trials", "3"))
    with pytest.raises(PipelineFileError, match="--pruner.*TunerGenetic"):
        apply_overrides(genetic, _args("--pruner", "median"))
    with pytest.raises(PipelineFileError, match="--strategy.*not an Optuna tuner"):
        apply_overrides(genetic, _args("--strategy", "hyperband"))
    with pytest.raises(ArloValueError, match="--n-seeds must be >= 1"):
        apply_overrides(_tuner_file(), _args("--n-seeds", "0"))


def test_set_values_ranges_and_unknown_names(small_pipeline):
    pf = _pipeline_file(small_pipeline)
    apply_overrides(pf, _args("--set", "fqi.n_estimators=7", "--set", "fqi.n_iterations=2:9", "--eval-episodes", "2"))
    params = pf.pipelines["pipe"].get_params()
    assert params["fqi.n_estimators"].current_actual_value == 7
    assert params["fqi.n_iterations"].range_of_values == [2, 9] and params["fqi.n_iterations"].to_mutate
    assert pf.pipelines["pipe"].eval_metric.n_episodes == 2
    with pytest.raises(ArloValueError, match="no hyper-parameter named \\['fqi.nope'\\].*fqi.n_estimators"):
        apply_overrides(pf, _args("--set", "fqi.nope=3"))
    with pytest.raises(ArloValueError, match="expected NAME=VALUE"):
        apply_overrides(pf, _args("--set", "fqi.n_estimators"))
    with pytest.raises(Exception, match="outside"):
        apply_overrides(pf, _args("--set", "fqi.n_estimators=500"))  # the range is [2, 50]


def test_params_yaml_flat_and_nested_ranges_stay_text(tmp_path, small_pipeline):
    path = tmp_path / "hp.yaml"
    path.write_text("fqi.n_estimators: 9\nfqi:\n  n_iterations: 3:20\n  random_state: {value: 4}\n")
    assert load_params_file(path) == {"fqi.n_estimators": 9, "fqi.n_iterations": "3:20", "fqi.random_state": {"value": 4}}
    pf = _pipeline_file(small_pipeline)
    apply_overrides(pf, _args("--params", str(path), "--set", "fqi.n_estimators=11"))  # --set wins
    params = pf.pipelines["pipe"].get_params()
    assert params["fqi.n_estimators"].current_actual_value == 11
    assert params["fqi.n_iterations"].range_of_values == [3, 20]
    assert params["fqi.random_state"].current_actual_value == 4


# -- one run end to end: flags reach the tuner, its files land in the run directory --------------------------------
TUNER_FILE = tuner_file("cli_flags", n_episodes=2, n_samples=200, n_iterations=(3, 2, 4), n_estimators=(3, 2, 5),
                        n_trials=20)


@pytest.mark.slow
def test_run_with_flags_writes_the_tuning_inside_the_run_directory(tmp_path):
    (tmp_path / "tune.py").write_text(TUNER_FILE)
    out = _run("-m", "arlo_dag", "run", "tune.py", "--cache-dir", "c", "--run-dir", "r", "--no-progress",
               "--n-trials", "2", "--sampler", "RANDOM", "--set", "fqi.n_estimators=6:8", "--verbosity", "0",
               "--study-name", "my_study",
               cwd=tmp_path, timeout=400)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "override:" in out.stdout and "n_trials = 2" in out.stdout
    df = pd.read_csv(tmp_path / "r" / "cli_flags" / "trials.csv")
    assert len(df) == 2
    column = next(c for c in df.columns if c.endswith("n_estimators"))
    assert df[column].between(6, 8).all()
    assert not (tmp_path / "arlo_runs").exists()  # one run directory per run
    assert (tmp_path / "r" / "results.json").exists()
    import optuna

    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(
        str(tmp_path / "r" / "cli_flags" / "optuna_journal.log")))
    assert optuna.get_all_study_names(storage) == ["my_study"]


def test_readme_command_line_names_only_real_flags():
    import re

    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    block = text.split("## Command line")[1].split("```")[1]
    documented = set(re.findall(r"--[a-z][a-z-]+", block))
    parser = build_parser()
    known = set()
    for action in parser._actions:  # the top level, then each subcommand's (and cache's sub-subcommands)
        known |= set(action.option_strings)
        for sub in getattr(action, "choices", None) or {}:
            sub_parser = action.choices[sub] if isinstance(action.choices, dict) else None
            for a in getattr(sub_parser, "_actions", []):
                known |= set(a.option_strings)
                for subsub in (a.choices or {}) if isinstance(a.choices, dict) else {}:
                    known |= {o for b in a.choices[subsub]._actions for o in b.option_strings}
    assert documented and documented <= known, documented - known
    for flag in ("--n-trials", "--sampler", "--set", "--params", "--pruner", "--eval-episodes", "--yes"):
        assert flag in documented
