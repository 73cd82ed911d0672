"""TunerOptuna: samplers, the trial table, cache reuse across trials, held-out seeds, resume after SIGKILL."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pandas as pd
import pytest

from arlo_dag import ArloValueError, HyperParameterError, LoadSameEnv, TunerOptuna
from arlo_dag.tuners.trials import run_trial  # noqa: F401  (importable for Dask workers)
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_fqi_params, tunable_offline_pipeline

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _tuner(tmp_path, name="opt", **kw):
    metric = car_on_hill_metric(3)
    pipe = tunable_offline_pipeline(metric, n_samples=300)
    kw.setdefault("n_trials", 4)
    kw.setdefault("n_holdout_seeds", 2)
    return TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("same_env"), obj_name=name,
                       run_dir=str(tmp_path / name), verbosity=0, progress=False, **kw)


@pytest.mark.slow
def test_tpe_table_cache_holdout_and_rerun(tmp_path):
    store = str(tmp_path / "store")
    tuner = _tuner(tmp_path, n_seeds=2, output_save_periodicity=2)
    best, best_eval = tuner.tune(env=car_on_hill_env(), store=store)
    run = tmp_path / "opt"
    df = pd.read_csv(run / "trials.csv")
    assert len(df) == 4 and set(df.status) == {"complete"}
    assert (df.n_seeds == 2).all() and "param:fqi.n_estimators" in df.columns
    assert len(pd.read_parquet(run / "trials.parquet")) == 4
    # the data generation stage ran once for the whole tuning (4 trials x 2 seeds)
    runs = [json.loads(x) for x in df.stages_run]
    assert sum(r.count("0:random_data") for r in runs) == 1
    assert runs[0].count("1:fqi") == 2
    assert best_eval == pytest.approx(df.eval_mean.max())
    assert best.block_eval == best_eval and best.is_learn_successful
    summary = json.load(open(run / "summary.json"))
    assert len(summary["holdout"]["seeds"]) == 2 and summary["holdout"]["tuning_eval_mean"] == best_eval
    assert not set(summary["holdout"]["seeds"]) & set(summary["tuning_seeds"])
    assert os.path.exists(run / "best_agent.pkl") and os.listdir(run / "agents")
    assert os.path.exists(run / "optuna_journal.log")
    # the same command again: the study is complete, nothing is recomputed
    again = _tuner(tmp_path, n_seeds=2)
    _, again_eval = again.tune(env=car_on_hill_env(), store=store)
    assert again.n_trials_run == 0 and again_eval == best_eval


@pytest.mark.slow
@pytest.mark.parametrize("sampler", ["RANDOM", "GRID", "CMA-ES"])
def test_other_samplers(tmp_path, sampler):
    tuner = _tuner(tmp_path, name=sampler.lower(), sampler=sampler, n_trials=3, n_holdout_seeds=0,
                   grid_points=2, create_heatmap=False)
    _, best_eval = tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))
    df = pd.read_csv(tmp_path / sampler.lower() / "trials.csv")
    assert len(df) == 3 and best_eval == pytest.approx(df.eval_mean.max())
    assert tuner.effective_sampler == sampler
    if sampler == "GRID":
        for col in ("param:fqi.n_iterations", "param:fqi.n_estimators"):
            assert set(df[col]) <= {1, 8, 2, 12}


@pytest.mark.slow
def test_cma_es_on_categorical_only_space_falls_back(tmp_path, capsys):
    from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor

    from arlo_dag import Categorical
    from stages import ModelGenerationMushroomOfflineFQI

    metric = car_on_hill_metric(2)
    params = tunable_fqi_params(to_mutate=False)
    params["approximator"] = Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor,
                                         possible_values=[ExtraTreesRegressor, RandomForestRegressor],
                                         to_mutate=True, obj_name="approx")
    fqi = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi", algo_params=params)
    pipe = tunable_offline_pipeline(metric, n_samples=200)
    pipe.list_of_block_objects[1] = fqi
    tuner = TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="cma",
                        sampler="CMA-ES", n_trials=2, n_holdout_seeds=0, run_dir=str(tmp_path / "cma"), verbosity=2,
                        progress=False)
    tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))
    assert tuner.effective_sampler == "TPE"
    out = capsys.readouterr()
    assert "'CMA-ES' does not work on categorical" in out.out + out.err  # the fall-back is said, not silent
    df = pd.read_csv(tmp_path / "cma" / "trials.csv")
    assert set(df["param:fqi.approximator"]) <= {"ExtraTreesRegressor", "RandomForestRegressor"}


def test_bad_input(tmp_path):
    metric = car_on_hill_metric(2)
    with pytest.raises(ArloValueError, match="sampler"):
        _tuner(tmp_path, sampler="SOBOL")
    with pytest.raises(ArloValueError, match="n_trials"):
        _tuner(tmp_path, n_trials=0)
    frozen = tunable_offline_pipeline(metric, n_samples=200, n_iterations=(3, 1, 8))
    for hp in frozen.list_of_block_objects[1].algo_params.values():
        hp.to_mutate = False
    tuner = TunerOptuna(block_to_opt=frozen, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="frozen",
                        run_dir=str(tmp_path / "frozen"), verbosity=0)
    tuner.block_to_opt.list_of_block_objects[1].n_train_samples.to_mutate = False
    with pytest.raises(HyperParameterError, match="no hyper-parameter with 'to_mutate' True"):
        tuner.tune(env=car_on_hill_env(), store=str(tmp_path / "store"))


_SCRIPT = textwrap.dedent("""
    import sys, json
    sys.path.insert(0, {root!r})
    from arlo_dag import LoadSameEnv, TunerOptuna
    from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline
    metric = car_on_hill_metric(3)
    pipe = tunable_offline_pipeline(metric, n_samples=400, n_iterations=(6, 4, 10), n_estimators=(8, 6, 12))
    tuner = TunerOptuna(block_to_opt=pipe, eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="resume",
                        n_trials=6, n_holdout_seeds=0, run_dir={run!r}, verbosity=0, progress=False,
                        create_heatmap=False)
    tuner.tune(env=car_on_hill_env(), store={store!r})
    print(json.dumps({{"run_this_call": tuner.n_trials_run}}))
""")


def _complete_in_study(run):
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    # the study is named after the tuner and the problem's fingerprint (problem.json says which)
    with open(os.path.join(run, "problem.json")) as fh:
        problem = json.load(fh)
    assert problem["study_name"] == f"resume-{problem['fingerprint'][:12]}"
    study = optuna.load_study(study_name=problem["study_name"], storage=JournalStorage(JournalFileBackend(
        os.path.join(run, "optuna_journal.log"))))
    return study, [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]


@pytest.mark.slow
def test_resume_after_sigkill_finishes_the_study_without_repeating_a_configuration(tmp_path):
    run, store = str(tmp_path / "resume"), str(tmp_path / "store")
    script = tmp_path / "tune.py"
    script.write_text(_SCRIPT.format(root=ROOT, run=run, store=store))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, str(script)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    table = os.path.join(run, "trials.jsonl")
    deadline = time.time() + 120
    while time.time() < deadline:
        if os.path.exists(table) and sum(1 for _ in open(table)) >= 2:
            break
        if proc.poll() is not None:
            pytest.fail(f"the tuning ended before it could be killed: {proc.stderr.read().decode()[-2000:]}")
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _, before = _complete_in_study(run)
    # a trial killed after the table got its result but before the study did is finished too: it is kept
    rows = [json.loads(line) for line in open(table) if line.strip().endswith("}")]
    done_before = {t.number for t in before} | {r["trial"] for r in rows if r["status"] == "complete"}
    assert 1 <= len(done_before) < 6
    values_before = {t.number: t.value for t in before}
    values_before.update({r["trial"]: r["eval_mean"] for r in rows if r["status"] == "complete"})
    out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    run_this_call = json.loads(out.stdout.strip().splitlines()[-1])["run_this_call"]
    study, after = _complete_in_study(run)
    assert len(after) == 6  # the study reaches n_trials
    assert run_this_call == 6 - len(done_before)  # finished trials were not recomputed
    assert all(study.trials[n].value == v for n, v in values_before.items())
    df = pd.read_csv(os.path.join(run, "trials.csv"))
    assert (df.status == "complete").sum() == 6 and df.trial.is_unique
    # the resumed sampler goes on from its kept state: no finished configuration is proposed again
    configurations = [tuple(sorted(t.params.items())) for t in after]
    assert len(set(configurations)) == 6, configurations
