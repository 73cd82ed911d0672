"""The README stays true: its pipeline example builds, and its Quickstart uses the pinned constraints."""

import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.mark.slow
def test_readme_example_defines_a_consistent_pipeline(tmp_path):
    from arlo_dag.app.pipeline_file import load_pipeline_file

    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    code = re.search(r"```python\n(# my_pipeline.py.*?)```", text, re.S).group(1)
    path = tmp_path / "my_pipeline.py"
    path.write_text(code)
    pf = load_pipeline_file(str(path))
    pipeline = pf.pipelines["fqi_on_car"]
    assert pipeline.consistency_check(env=pf.env)
    assert "fqi.n_estimators" in pipeline.get_params()


def test_quickstart_and_ci_use_the_constraints():
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    quick = text.split("## Quickstart")[1].split("##")[0]
    commands = [line for line in quick.splitlines() if line.startswith("python3 -m venv")]
    assert len(commands) == 2 and all("-c constraints.txt" in c for c in commands)
    ci = open(os.path.join(ROOT, ".ci", "run"), encoding="utf-8").read()
    assert commands[1].replace("pip install", "pip install -q") in ci
    assert "torch==2.13.0" in open(os.path.join(ROOT, "constraints.txt")).read()
