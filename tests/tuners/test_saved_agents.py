"""The run directory's saved agents (named by block, generation, agent and trial), their dates, and
load_tuning()."""

import json
import os

import pytest

from arlo_dag import (
    ArloValueError,
    TunerGenetic,
    TunerOptuna,
    load_tuning,
)
from pipelines.tune_problems import car_on_hill_env
from tests.helpers.score_toys import score_tuner as _score_tuner


# -- saved agents, dates, load_tuning ---------------------------------------------------------------------
@pytest.mark.slow
def test_genetic_agents_are_named_by_block_generation_agent_and_trial(tmp_path):
    tuner = _score_tuner(TunerGenetic, tmp_path, name="gen", n_agents=3, n_generations=2,
                         output_save_periodicity=1)
    best, best_eval = tuner.tune(env=car_on_hill_env(), store=False)
    run_dir = tuner.run_dir
    names = sorted(os.listdir(os.path.join(run_dir, "agents")))
    df = tuner.trials_dataframe()
    expected = sorted(f"{tuner.block_to_opt.obj_name}_Gen_{int(g)}_Agent_{int(a)}_trial_{int(t):05d}.pkl"
                      for g, a, t in zip(df.generation, df.agent, df.trial))
    assert names == expected and len(names) == len(df) == 5  # 3 + (3 - 1 elite kept)
    assert names[0] == "score_block_Gen_0_Agent_0_trial_00000.pkl"
    # best_performant_elitism: slot 0 of generation 1 is the elite (not re-run): offspring are agents 1, 2
    assert sorted(df[df.generation == 1].agent) == [1, 2]

    problem = json.load(open(os.path.join(run_dir, "problem.json")))
    summary = json.load(open(os.path.join(run_dir, "summary.json")))
    assert problem["created"] and problem["last_resumed"] is None
    assert summary["created"] == problem["created"] and summary["finished"] >= summary["created"]

    run = load_tuning(run_dir)
    # one naming for every tuner: param:<flat name>, '<block obj_name>.<key>'
    assert len(run) == 5 and {"trial", "generation", "agent", "eval_mean", "param:score_block.k",
                              "param:score_block.c"} <= set(run.trials)
    assert run.trials["agent_path"].notna().all()
    row = run.trials.iloc[3]
    agent = run.load_agent(int(row["trial"]))
    assert agent.get_params()["k"].current_actual_value == row["param:score_block.k"]
    assert agent.block_eval == row["eval_mean"]
    assert run.params[int(row["trial"])]["score_block.c"] == row["param:score_block.c"]
    assert run.summary["best_trial"] == tuner.best_trial["trial"]
    assert run.load_best_agent().get_params()["k"].current_actual_value == best.get_params()["k"].current_actual_value
    assert len(run.agents()) == 5

    # resuming keeps the creation date and records the resume
    again = _score_tuner(TunerGenetic, tmp_path, name="gen", n_agents=3, n_generations=2,
                         output_save_periodicity=1)
    again.tune(env=car_on_hill_env(), store=False)
    problem2 = json.load(open(os.path.join(run_dir, "problem.json")))
    assert problem2["created"] == problem["created"] and problem2["last_resumed"] is not None


@pytest.mark.slow
def test_optuna_agents_and_load_tuning(tmp_path):
    tuner = _score_tuner(TunerOptuna, tmp_path, name="opt", n_trials=4, sampler="RANDOM", output_save_periodicity=2)
    tuner.tune(env=car_on_hill_env(), store=False)
    run = load_tuning(tuner.run_dir)
    saved = run.agent_paths()
    # every 2nd trial, plus every new best
    assert {1, 3} <= set(saved)
    assert all(os.path.basename(p) == f"trial_{t:05d}.pkl" for t, p in saved.items())
    unsaved = sorted(set(run.trials.trial) - set(saved))
    if unsaved:
        with pytest.raises(ArloValueError, match="no saved agent"):
            run.load_agent(unsaved[0])
    with pytest.raises(ArloValueError, match="not in the trial table"):
        run.load_agent(99)
    with pytest.raises(ArloValueError, match="not a directory"):
        load_tuning(str(tmp_path / "nowhere"))
    os.makedirs(tmp_path / "empty")
    with pytest.raises(ArloValueError, match="not a tuner's run directory"):
        load_tuning(str(tmp_path / "empty"))
