"""The distributions a library module belongs to, remembered across processes (arlo_dag.identity.distributions):
the same answers as importlib.metadata, and never a stale version after an upgrade."""

import importlib.metadata
import json
import os
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

_PROBE = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    from arlo_dag.identity.code_identity import library_of
    print(json.dumps([library_of("fakelib"), library_of("numpy")]))
""")


def _fake_dist(site, version):
    """A distribution 'fakelib' of ``version`` in ``site`` (its package and its metadata), replacing any other."""
    for name in os.listdir(site):
        if name.startswith("fakelib-"):
            for f in os.listdir(os.path.join(site, name)):
                os.remove(os.path.join(site, name, f))
            os.rmdir(os.path.join(site, name))
    pkg = os.path.join(site, "fakelib")
    os.makedirs(pkg, exist_ok=True)
    with open(os.path.join(pkg, "__init__.py"), "w") as fh:
        fh.write(f"VERSION = {version!r}\n")
    info = os.path.join(site, f"fakelib-{version}.dist-info")
    os.makedirs(info)
    with open(os.path.join(info, "METADATA"), "w") as fh:
        fh.write(f"Metadata-Version: 2.1\nName: fakelib\nVersion: {version}\n")
    with open(os.path.join(info, "top_level.txt"), "w") as fh:
        fh.write("fakelib\n")


def _probe(tmp_path, site, cache):
    script = tmp_path / "probe.py"
    script.write_text(_PROBE)
    env = {**os.environ, "ARLO_DAG_DIST_CACHE": str(cache), "PYTHONPATH": ROOT}
    res = subprocess.run([sys.executable, str(script), str(site)], capture_output=True, text=True, env=env, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_answers_equal_importlib_metadata():
    from arlo_dag.identity.distributions import distribution_names, distribution_version

    mapping = importlib.metadata.packages_distributions()
    for top in ("numpy", "sklearn", "mushroom_rl", "optuna"):
        assert distribution_names(top) == sorted(set(mapping[top]))
        for name in distribution_names(top):
            assert distribution_version(name) == importlib.metadata.version(name)
    assert distribution_names("no_such_top_level_module") == []


@pytest.mark.slow
def test_an_upgrade_is_seen_by_the_next_process(tmp_path):
    """The file of answers is named after the installation: an upgraded distribution (its dist-info
    renamed, as pip does) is read afresh, never served the remembered version."""
    site, cache = tmp_path / "site-packages", tmp_path / "cache"
    site.mkdir()
    _fake_dist(str(site), "1.0")
    first = _probe(tmp_path, site, cache)
    assert first[0] == "fakelib==1.0"
    assert len(os.listdir(cache)) == 1  # remembered
    assert _probe(tmp_path, site, cache) == first  # and read back
    _fake_dist(str(site), "2.0")
    second = _probe(tmp_path, site, cache)
    assert second[0] == "fakelib==2.0"
    assert second[1] == first[1]


@pytest.mark.slow
def test_an_unwritable_cache_is_passed_over(tmp_path):
    site = tmp_path / "site-packages"
    site.mkdir()
    _fake_dist(str(site), "1.0")
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    assert _probe(tmp_path, site, blocker / "cache")[0] == "fakelib==1.0"
    assert _probe(tmp_path, site, "off")[0] == "fakelib==1.0"
