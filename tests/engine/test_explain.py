"""``--explain`` prints the plan without running it, and says why each miss misses; ``--recompute``."""

import textwrap

import pytest

from arlo_dag.app.cli import main
from arlo_dag.engine.explain import explain_plan
from tests.identity.test_mutation_catalogue import fqi_pipeline, shift_pipeline


@pytest.fixture
def env():
    from stages import BaseCarOnHill

    return BaseCarOnHill(obj_name="car", verbosity=0)


@pytest.mark.slow
def test_explain_before_and_after_a_run(env, store):
    plan = shift_pipeline(1.0).plan(env=env)
    first = explain_plan(plan, store, "catalogue")
    assert [e.status for e in first] == ["miss", "miss"]
    assert "not run before" in first[0].reasons[0]
    assert not store.entries()  # nothing ran
    shift_pipeline(1.0).learn(env=env, store=store, progress=False)
    again = explain_plan(shift_pipeline(1.0).plan(env=env), store, "catalogue")
    assert [e.status for e in again] == ["hit", "hit"]


def test_explain_names_the_param_and_the_upstream(env, store):
    shift_pipeline(1.0).learn(env=env, store=store, progress=False)
    expl = explain_plan(shift_pipeline(2.0).plan(env=env), store, "catalogue")
    assert [e.status for e in expl] == ["hit", "miss"]
    assert expl[1].reasons == ["param 'extra' changed"]
    expl = explain_plan(shift_pipeline(1.0, n_samples=50).plan(env=env), store, "catalogue")
    assert expl[0].reasons == ["param 'n_samples' changed"]
    assert expl[1].reasons == ["its upstream 0:gen misses"]


def test_explain_names_the_changed_code_and_seed(env, store, monkeypatch):
    import tests.identity.test_mutation_catalogue as cat

    shift_pipeline(1.0).learn(env=env, store=store, progress=False)
    original = cat.scalar_of

    def scalar_of(value):
        return original(value) + 1.0

    monkeypatch.setattr(cat, "scalar_of", scalar_of)
    expl = explain_plan(shift_pipeline(1.0).plan(env=env), store, "catalogue")
    assert expl[1].status == "miss"
    assert any("code changed" in r and "scalar_of" in r for r in expl[1].reasons), expl[1].reasons
    monkeypatch.undo()
    expl = explain_plan(shift_pipeline(1.0, seeder=9).plan(env=env), store, "catalogue")
    assert "the seed changed (2 -> 9)" in expl[0].reasons


@pytest.mark.slow
def test_explain_names_a_library_version(env, store, monkeypatch):
    import arlo_dag.identity.code_identity as ci

    fqi_pipeline().learn(env=env, store=store, progress=False)
    for mod in [m for m in list(ci._KIND) if m == "sklearn" or m.startswith("sklearn.")]:
        monkeypatch.setitem(ci._KIND, mod, "scikit-learn==999.0")
    expl = explain_plan(fqi_pipeline().plan(env=env), store, "catalogue_fqi")
    assert expl[1].status == "miss"
    assert any("scikit-learn==999.0" in r for r in expl[1].reasons), expl[1].reasons


def _pipeline_file(tmp_path, extra):
    path = tmp_path / "pipe.py"
    path.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(__import__("pathlib").Path(__file__).resolve().parents[2])!r})
        from tests.identity.test_mutation_catalogue import shift_pipeline
        from stages import BaseCarOnHill
        env = BaseCarOnHill(obj_name="car", verbosity=0)
        pipeline = shift_pipeline({extra})
    """))
    return str(path)


@pytest.mark.slow
def test_cli_explain_runs_nothing_and_recompute_forces(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cache = str(tmp_path / "cache")
    assert main(["run", _pipeline_file(tmp_path, 1.0), "--cache-dir", cache, "--explain"]) == 0
    out = capsys.readouterr().out
    assert "nothing run" in out and out.count("miss") == 2
    assert not (tmp_path / "runs").exists()
    assert main(["run", _pipeline_file(tmp_path, 1.0), "--cache-dir", cache, "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["run", _pipeline_file(tmp_path, 2.0), "--cache-dir", cache, "--explain"]) == 0
    out = capsys.readouterr().out
    assert "param 'extra' changed" in out and out.count(" hit ") == 1
    assert main(["run", _pipeline_file(tmp_path, 1.0), "--cache-dir", cache, "--no-progress",
                 "--recompute", "shift"]) == 0
    out = capsys.readouterr().out
    assert "forced" in out and "1/2 stages from the cache" in out


def test_recompute_of_an_unknown_stage_is_refused(env, store):
    from arlo_dag.core.errors import ArloValueError

    with pytest.raises(ArloValueError, match="no stage named"):
        shift_pipeline(1.0).learn(env=env, store=store, progress=False, recompute=["nope"])
