"""A key does not depend on where the framework is installed: the same code, checked out in two folders,
plans the default pipeline under the same keys (fresh processes).  The folders of the interpreter, the
libraries and the framework only decide whose reads are recorded; they are not inputs of a stage."""

import os
import pathlib
import re
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _checkout(folder):
    for part in ("arlo_dag", "stages", "pipelines"):
        shutil.copytree(ROOT / part, folder / part, ignore=shutil.ignore_patterns("__pycache__"))
    return folder


def _plan_keys(checkout, store):
    env = {**os.environ, "PYTHONPATH": str(checkout), "PYTHONDONTWRITEBYTECODE": "1"}
    done = subprocess.run([sys.executable, "-m", "arlo_dag", "run", "--explain", "--no-progress", "--cache-dir",
                           str(store)], cwd=checkout, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    keys = re.findall(r"^\s+\S+\((\w+)\)\s+miss\s+([0-9a-f]{12})", done.stdout, flags=re.M)
    assert len(keys) == 5, done.stdout  # the default pipeline's five stages
    return keys


@pytest.mark.slow
def test_the_same_code_in_two_folders_plans_the_same_keys(tmp_path):
    one = _plan_keys(_checkout(tmp_path / "one"), tmp_path / "store")
    other = _plan_keys(_checkout(tmp_path / "elsewhere" / "two"), tmp_path / "store")
    assert one == other


def test_a_distribution_installed_in_two_environments_has_one_files_digest():
    """A RECORD's console scripts (``../../../bin/f2py``, whose first line names the environment's interpreter)
    and ``direct_url.json`` differ between two virtualenvs holding the same wheel: they are not in the digest,
    which still follows every file of the distribution's own folders."""
    from arlo_dag.identity.distributions import record_digest

    files = ("numpy/__init__.py,sha256=Xb0cRtx1Zgqj1Ih3iNHgX8yhZ0Xn3Cq7kZb0Tn4g3cY,26\n"
             "numpy/_core/multiarray.py,sha256=2YNbHOjPqVtQhw3g3vw5BlcJK5Q2s6xAbLG8Wvx3O9s,1204\n"
             "numpy-2.4.6.dist-info/RECORD,,\n")
    here = ("../../../bin/f2py,sha256=YvfyHXnQKxls2xGEXH0QTdvwfXIuGJsre_c720_oDtk,228\n" + files
            + "numpy-2.4.6.dist-info/direct_url.json,sha256=aaaa,61\n")
    there = ("../../../bin/f2py,sha256=GRJ9yFHMdRucRGYErokAwYB1SXK09qUdzSuB6a3oWMw,225\n" + files
             + "numpy-2.4.6.dist-info/direct_url.json,sha256=bbbb,58\n")
    assert record_digest(here) == record_digest(there) == record_digest(files)
    other_code = there.replace("sha256=2YNbHOjP", "sha256=3YNbHOjP")
    assert record_digest(other_code) != record_digest(there)
    assert record_digest("") == "" and record_digest("../../../bin/f2py,sha256=x,1\n") == ""


def _fake_install(site, script_hash):
    """A distribution ``fakedist`` 1.0 (module ``fakemod``) in ``site``, its RECORD listing a console script
    outside its folders with ``script_hash`` (as an install into another virtualenv writes another one)."""
    (site / "fakemod").mkdir(parents=True)
    (site / "fakemod" / "__init__.py").write_text("VALUE = 1\n")
    info = site / "fakedist-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakedist\nVersion: 1.0\n")
    (info / "top_level.txt").write_text("fakemod\n")
    (info / "RECORD").write_text(f"../../../bin/fakedist,sha256={script_hash},230\n"
                                 "fakemod/__init__.py,sha256=x4Gx1VpJKM3tJ9N7o5EoeYbu8tjI6vmcRKbR0a8JNlk,10\n"
                                 "fakedist-1.0.dist-info/RECORD,,\n")


def _files_digest(site):
    code = "from arlo_dag.identity.distributions import distribution_files_digest as d; print(d('fakedist'))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)]), "ARLO_DAG_DIST_CACHE": "off"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.strip()


@pytest.mark.slow
def test_the_same_files_installed_in_two_environments_have_one_digest_in_fresh_processes(tmp_path):
    _fake_install(tmp_path / "a", "YvfyHXnQKxls2xGEXH0QTdvwfXIuGJsre_c720_oDtk")
    _fake_install(tmp_path / "b", "GRJ9yFHMdRucRGYErokAwYB1SXK09qUdzSuB6a3oWMw")
    assert _files_digest(tmp_path / "a") == _files_digest(tmp_path / "b") != ""
    (tmp_path / "b" / "fakedist-1.0.dist-info" / "RECORD").write_text(
        (tmp_path / "b" / "fakedist-1.0.dist-info" / "RECORD").read_text().replace("sha256=x4Gx", "sha256=y4Gx"))
    assert _files_digest(tmp_path / "a") != _files_digest(tmp_path / "b")  # other code: another digest
