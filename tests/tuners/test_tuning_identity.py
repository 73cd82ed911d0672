"""Tuning identity: a tuning's run directory and study are bound to a fingerprint of the problem.

The same problem resumes (and raising ``n_trials`` / ``n_generations`` goes on); a changed problem
(metric, search range, the data block's ``n_samples``, the sampler...) starts a new study in a fresh
run directory, says why, and leaves the old run directory untouched beside it.  The trial table is
lossless: a categorical is recorded by its index into ``possible_values``, so the best agent is
rebuilt with exactly the best trial's value (lists, objects), at the end and after a resume.

The block here is a cheap custom one whose score depends only on its hyper-parameters.
"""

import json
import os

import pytest
from mushroom_rl.policy import EpsGreedy
from mushroom_rl.utils.parameters import Parameter

from arlo_dag import BlockOutput, Categorical, Integer, LoadSameEnv, OfflineRLPipeline, TunerGenetic, TunerOptuna
from arlo_dag.blocks.kinds import ModelGeneration
from arlo_dag.engine.metric import Metric
from arlo_dag.engine.output import Capabilities, stage
from pipelines.tune_problems import car_on_hill_env
from stages import DataGenerationRandomUniformPolicy


def _epsilon(policy):
    return policy._epsilon.get_value()


@stage(version="1")
def _score_stage(params, data, env, seed):
    """Score: wider layers are better, a smaller epsilon is better, a larger k is a little better."""
    score = sum(params["layers"]) / 100.0 - 10.0 * _epsilon(params["policy"]) + 0.01 * params["k"]
    if data is not None:
        score += 0.0 * len(data)
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env, extras={"score": score})


class _ScoreBlock(ModelGeneration):
    capabilities = Capabilities(online=True, offline=True)
    stage_function = staticmethod(_score_stage)

    def default_algo_params(self):
        return {}


class _ScoreMetric(Metric):
    """Reads the block's score (times ``weight``)."""

    def __init__(self, obj_name="score", weight=1.0, **kw):
        super().__init__(obj_name=obj_name, **kw)
        self.weight = weight

    def config(self):
        return {"weight": self.weight}

    def evaluate(self, block_res, block=None, train_data=None, env=None):
        self.eval_mean = block_res.extras["score"] * self.weight
        return self.eval_mean


LAYERS = [[64, 64], [300, 300]]


def _params(k_range=(1, 5), layers=None, epsilons=(0.5, 0.01)):
    policies = [EpsGreedy(epsilon=Parameter(value=e)) for e in epsilons]
    layers = layers or [list(v) for v in LAYERS]
    return {
        "layers": Categorical(hp_name="layers", current_actual_value=layers[0], possible_values=layers, to_mutate=True,
                              obj_name="layers"),
        "policy": Categorical(hp_name="policy", current_actual_value=policies[0], possible_values=policies,
                              to_mutate=True, obj_name="policy"),
        "k": Integer(hp_name="k", current_actual_value=k_range[0], range_of_values=list(k_range), to_mutate=True,
                     obj_name="k"),
    }


def _block(metric, **kw):
    return _ScoreBlock(eval_metric=metric, obj_name="score_block", algo_params=_params(**kw), verbosity=0)


def _pipeline(metric, n_samples=20, **kw):
    gen = DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name="data", verbosity=0, algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples, obj_name="n_samples")})
    return OfflineRLPipeline([gen, _block(metric, **kw)], eval_metric=metric, obj_name="pipe")


def _optuna(tmp_path, block=None, metric=None, name="tid", n_trials=3, **kw):
    metric = metric or _ScoreMetric()
    kw = {"progress": False, "verbosity": 3, **kw}
    return TunerOptuna(block_to_opt=block or _block(metric), eval_metric=metric, input_loader=LoadSameEnv("e"),
                       obj_name=name, run_dir=str(tmp_path / name), n_trials=n_trials, n_holdout_seeds=0,
                       create_heatmap=False, **kw)


def _genetic(tmp_path, block=None, metric=None, name="tid", **kw):
    metric = metric or _ScoreMetric()
    kw.setdefault("n_agents", 3)
    kw.setdefault("n_generations", 2)
    kw = {"progress": False, "verbosity": 3, **kw}
    return TunerGenetic(block_to_opt=block or _block(metric), eval_metric=metric, input_loader=LoadSameEnv("e"),
                        obj_name=name, run_dir=str(tmp_path / name), n_holdout_seeds=0, create_heatmap=False, **kw)


def _tune(tuner, store=False):
    return tuner.tune(env=car_on_hill_env(), store=store)


def _snapshot(directory):
    """``{relative path: bytes}`` of every file under ``directory``."""
    out = {}
    for root, _, files in os.walk(directory):
        for f in files:
            path = os.path.join(root, f)
            with open(path, "rb") as fh:
                out[os.path.relpath(path, directory)] = fh.read()
    return out


def _problem(run):
    with open(os.path.join(run, "problem.json"), encoding="utf-8") as fh:
        return json.load(fh)


# -- the same problem resumes --------------------------------------------------------------------------------
@pytest.mark.slow
def test_same_problem_resumes_and_more_trials_go_on(tmp_path, capsys):
    first = _optuna(tmp_path, n_trials=2)
    _tune(first)
    run = tmp_path / "tid"
    problem = _problem(run)
    assert first.n_trials_run == 2 and problem["fingerprint"] == first.problem_fingerprint
    assert problem["study_name"] == f"tid-{problem['fingerprint'][:12]}"
    assert {"block", "metric", "input_loader", "inputs", "seeds", "sampler", "param:score_block.layers", "param:score_block.k"} \
        <= set(problem["parts"])
    assert problem["parts"]["param:score_block.k"]["description"]["range_of_values"] == [1, 5]
    again = _optuna(tmp_path, n_trials=2, verbosity=0, progress=True, output_save_periodicity=7)  # neutral changes
    _tune(again)
    assert again.n_trials_run == 0 and again.problem_fingerprint == first.problem_fingerprint
    more = _optuna(tmp_path, n_trials=3)
    capsys.readouterr()
    _tune(more)
    assert more.n_trials_run == 1 and len(more.trial_rows) == 3
    assert "2 of 3 trials already done" in capsys.readouterr().out
    assert sorted(os.listdir(tmp_path)) == ["tid"]  # nothing moved aside


@pytest.mark.slow
def test_genetic_same_problem_replays_and_more_generations_go_on(tmp_path):
    first = _genetic(tmp_path)
    _tune(first)
    rows = [dict(r) for r in first.trial_rows]
    assert first.n_trials_run == len(rows) == 5  # 3 + 2 (the elite is kept, not re-run)
    again = _genetic(tmp_path)
    _tune(again)
    assert again.n_trials_run == 0 and again.trial_rows == rows
    more = _genetic(tmp_path, n_generations=3)
    _tune(more)
    assert more.n_trials_run == 2 and more.trial_rows[:5] == rows and len(more.trial_rows) == 7
    assert sorted(os.listdir(tmp_path)) == ["tid"]


# -- a changed problem starts afresh, says why, keeps the old run --------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("tuner_kind", ["optuna", "genetic"])
@pytest.mark.parametrize("change,reason", [
    ("metric", "the metric changed (config: {\"weight\": 1.0} -> {\"weight\": 2.0})"),
    ("range", "the search range of score_block.k changed from [1, 5] to [1, 6]"),
    ("n_samples", "the value of data.n_samples changed from 20 to 30"),
    ("sampler", "the sampler changed"),
    ("epsilon", "the possible values of score_block.policy changed"),  # two EpsGreedy of other epsilons
])
def test_changed_problem_starts_a_new_study_and_says_why(tmp_path, capsys, tuner_kind, change, reason):
    make = _optuna if tuner_kind == "optuna" else _genetic

    def tuner(changed):
        metric = _ScoreMetric(weight=2.0 if changed and change == "metric" else 1.0)
        pipe = _pipeline(metric, n_samples=30 if changed and change == "n_samples" else 20,
                         k_range=(1, 6) if changed and change == "range" else (1, 5),
                         epsilons=(0.5, 0.02) if changed and change == "epsilon" else (0.5, 0.01))
        kw = {}
        if changed and change == "sampler":
            kw = {"sampler": "RANDOM"} if tuner_kind == "optuna" else {"prob_point_mutation": 0.9}
        return make(tmp_path, block=pipe, metric=metric, **kw)

    old = tuner(False)
    _tune(old)
    run = tmp_path / "tid"
    before = _snapshot(run)
    old_fp = old.problem_fingerprint
    capsys.readouterr()
    new = tuner(True)
    _tune(new)
    out = capsys.readouterr().out
    assert new.problem_fingerprint != old_fp
    assert new.n_trials_run == len(new.trial_rows) == len(old.trial_rows)  # a new study: every trial ran
    assert "the tuning problem changed" in out
    if change == "sampler":
        reason = ("the sampler changed (sampler: \"TPE\" -> \"RANDOM\")" if tuner_kind == "optuna"
                  else "the sampler changed (prob_point_mutation: 0.5 -> 0.9)")
    assert reason in out
    moved = tmp_path / f"tid.{old_fp[:8]}"
    assert f"moved, untouched, to '{moved}'" in out
    assert _snapshot(moved) == before  # the old run directory is intact
    assert _problem(run)["fingerprint"] == new.problem_fingerprint
    # going back to the first problem moves its run directory back and resumes it: nothing runs
    back = tuner(False)
    _tune(back)
    assert back.n_trials_run == 0 and back.problem_fingerprint == old_fp
    assert _problem(run)["fingerprint"] == old_fp and os.path.isdir(tmp_path / f"tid.{new.problem_fingerprint[:8]}")


@pytest.mark.slow
def test_resume_false_moves_the_run_aside(tmp_path):
    first = _optuna(tmp_path, n_trials=2)
    _tune(first)
    before = _snapshot(tmp_path / "tid")
    fresh = _optuna(tmp_path, n_trials=2)
    fresh.tune(env=car_on_hill_env(), store=False, resume=False)
    assert fresh.n_trials_run == 2
    assert _snapshot(tmp_path / f"tid.{first.problem_fingerprint[:8]}") == before


@pytest.mark.slow
def test_shared_storage_url_never_mixes_problems(tmp_path):
    url = f"sqlite:///{tmp_path / 'shared.db'}"
    a = _optuna(tmp_path, n_trials=2, storage=url)
    _tune(a)
    b = _optuna(tmp_path, block=_block(_ScoreMetric(), k_range=(2, 7)), n_trials=2, storage=url)
    _tune(b)
    assert b.n_trials_run == 2
    import optuna

    names = set(optuna.get_all_study_names(storage=url))
    assert names == {a.study_name, b.study_name} and a.study_name != b.study_name
    assert len(optuna.load_study(study_name=b.study_name, storage=url).trials) == 2
    assert len(optuna.load_study(study_name=a.study_name, storage=url).trials) == 2
    # the study of the range-[2, 7] problem only holds values of that range
    assert all(2 <= t.params["score_block.k"] <= 7 for t in optuna.load_study(study_name=b.study_name, storage=url).trials)


@pytest.mark.slow
def test_unhashable_problem_is_never_resumed_and_says_why(tmp_path, capsys, monkeypatch):
    import arlo_dag.tuners.identity as identity
    from arlo_dag.identity.hashing import Unhashable

    real = identity.hash_value

    def picky(value):
        if isinstance(value, _ScoreMetric):
            raise Unhashable("a test metric that cannot be hashed")
        return real(value)

    monkeypatch.setattr(identity, "hash_value", picky)
    first = _optuna(tmp_path, n_trials=2)
    _tune(first)
    assert "cannot be fingerprinted (metric: a test metric that cannot be hashed)" in capsys.readouterr().out
    again = _optuna(tmp_path, n_trials=2)
    _tune(again)
    assert again.n_trials_run == 2 and again.problem_fingerprint != first.problem_fingerprint
    assert "never resumed" in capsys.readouterr().out
    assert _problem(tmp_path / "tid")["unhashable"] == {"metric": "a test metric that cannot be hashed"}


# -- a lossless trial table ----------------------------------------------------------------------------------
def _check_best_rebuilt(tuner, best):
    row = tuner.best_trial
    params = best.get_params()
    assert params["layers"].current_actual_value == LAYERS[row["param_index:score_block.layers"]]
    assert _epsilon(params["policy"].current_actual_value) == [0.5, 0.01][row["param_index:score_block.policy"]]
    assert params["k"].current_actual_value == row["param:score_block.k"]
    assert row["param:score_block.layers"] == json.dumps(LAYERS[row["param_index:score_block.layers"]])
    # the score of the rebuilt agent is the best trial's score
    expected = sum(params["layers"].current_actual_value) / 100 - 10 * _epsilon(params["policy"].current_actual_value) \
        + 0.01 * params["k"].current_actual_value
    assert best.block_eval == pytest.approx(expected) == pytest.approx(row["eval_mean"])


@pytest.mark.slow
@pytest.mark.parametrize("tuner_kind", ["optuna", "genetic"])
def test_list_and_object_categoricals_rebuild_the_best_agent_exactly(tmp_path, tuner_kind):
    def make():
        if tuner_kind == "optuna":  # the grid over the two categoricals (k fixed by a one-point range)
            return _optuna(tmp_path, block=_block(_ScoreMetric(), k_range=(3, 3)), n_trials=4, sampler="GRID")
        return _genetic(tmp_path, n_agents=4, n_generations=2, seeder=4)  # its search finds (1, 1)

    tuner = make()
    best, best_eval = _tune(tuner)
    row = tuner.best_trial
    # the best is the second of each list: rebuilding from the first match would give the wrong agent
    assert row["param_index:score_block.layers"] == 1 and row["param_index:score_block.policy"] == 1
    assert best_eval == max(r["eval_mean"] for r in tuner.trial_rows)
    _check_best_rebuilt(tuner, best)
    summary = tuner.summary()
    assert summary["best_params_index"] == {"score_block.layers": 1, "score_block.policy": 1}
    assert summary["best_params"]["score_block.layers"] == "[300, 300]"
    assert summary["best_params"]["score_block.policy"].startswith("EpsGreedy#")
    # every row's readable form and index agree
    for r in tuner.trial_rows:
        assert r["param:score_block.layers"] == json.dumps(LAYERS[r["param_index:score_block.layers"]])
    # the table round-trips through trials.jsonl: a resumed tuning rebuilds the same best agent
    rows = [dict(r) for r in tuner.trial_rows]
    resumed = make()
    best_again, eval_again = _tune(resumed)
    assert resumed.n_trials_run == 0 and resumed.trial_rows == rows and eval_again == best_eval
    _check_best_rebuilt(resumed, best_again)
    with open(tmp_path / "tid" / "trials.jsonl", encoding="utf-8") as fh:
        assert [json.loads(line) for line in fh] == rows


def test_a_table_without_index_is_refused_not_guessed(tmp_path):
    tuner = _optuna(tmp_path, n_trials=1)
    row = {"param:score_block.layers": "[300, 300]", "param:score_block.policy": "EpsGreedy", "param:score_block.k": 2}
    from arlo_dag import ArloValueError

    with pytest.raises(ArloValueError, match="no valid index 'param_index:score_block.layers'"):
        tuner._best_hps_from_row(row)


@pytest.mark.slow
def test_a_run_directory_without_problem_json_is_moved_aside(tmp_path, capsys):
    legacy = tmp_path / "tid"
    legacy.mkdir()
    (legacy / "trials.jsonl").write_text('{"trial": 0, "status": "complete", "eval_mean": 99.0, "param:score_block.k": 1}\n')
    tuner = _optuna(tmp_path, n_trials=2)
    _tune(tuner)
    assert tuner.n_trials_run == 2 and tuner.best_agent_eval < 99.0  # the old row is not taken for this problem
    assert "has no readable problem.json" in capsys.readouterr().out
    assert (tmp_path / "tid.unversioned" / "trials.jsonl").read_text().startswith('{"trial": 0')


@pytest.mark.slow
def test_genetic_resumes_a_cut_table_and_reruns_from_a_row_that_does_not_match(tmp_path):
    full = _genetic(tmp_path)
    _tune(full)
    rows = [dict(r) for r in full.trial_rows]
    table = tmp_path / "tid" / "trials.jsonl"
    lines = table.read_text().splitlines()
    table.write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])  # killed while writing trial 3
    cut = _genetic(tmp_path)
    _tune(cut)
    assert cut.n_trials_run == 2 and cut.trial_rows == rows[:3] + cut.trial_rows[3:]
    assert [r["eval_mean"] for r in cut.trial_rows] == [r["eval_mean"] for r in rows]
    # a row that the replayed search does not produce (here: another k) is run again, with every later row
    edited = [json.loads(line) for line in table.read_text().splitlines()]
    edited[1]["param:score_block.k"] = 99
    table.write_text("".join(json.dumps(r) + "\n" for r in edited))
    again = _genetic(tmp_path)
    _tune(again)
    assert again.n_trials_run == len(rows) - 1
    assert [r["param:score_block.k"] for r in again.trial_rows] == [r["param:score_block.k"] for r in rows]


@pytest.mark.slow
def test_a_run_directory_of_an_earlier_table_format_is_moved_aside_and_says_why(tmp_path, capsys):
    first = _optuna(tmp_path, n_trials=1)
    _tune(first)
    problem = _problem(tmp_path / "tid")
    problem["format"] = 1  # a run directory written before the one-naming table (format 2): its fingerprint
    problem["fingerprint"] = "f1" + problem["fingerprint"][2:]  # hashed the format too
    with open(tmp_path / "tid" / "problem.json", "w", encoding="utf-8") as fh:
        json.dump(problem, fh)
    capsys.readouterr()
    again = _optuna(tmp_path, n_trials=1)
    _tune(again)
    assert again.n_trials_run == 1
    assert "made by an earlier version of the tuners (format 1, now 2)" in capsys.readouterr().out
