"""Importing the engine and the tuners loads none of torch, scikit-learn, MushroomRL.

A Dask worker that unpickles a trial imports ``arlo_dag.tuners`` and ``arlo_dag.engine``; were they to
import MushroomRL (whose package import loads torch, scikit-learn, gymnasium, mujoco and OpenCV), each
worker would grow from ~60 MiB to ~470 MiB whatever its stages do.  Each check runs in a fresh
interpreter, since the test process has imported all of them already.
"""

import os
import subprocess
import sys

import pytest

HEAVY = ("torch", "sklearn", "mushroom_rl")

_CHECK = """
import importlib, sys
for name in sys.argv[1:]:
    importlib.import_module(name)
print(",".join(m for m in {heavy!r} if m in sys.modules))
"""


def _heavy_after_import(*modules):
    out = subprocess.run([sys.executable, "-c", _CHECK.format(heavy=HEAVY), *modules], capture_output=True,
                         text=True, timeout=120, check=True)
    return out.stdout.strip()


@pytest.mark.slow
@pytest.mark.parametrize("modules", [
    ("arlo_dag.engine",),
    ("arlo_dag.tuners",),
    ("arlo_dag.tuners.base", "arlo_dag.tuners.trials", "arlo_dag.engine.executor", "arlo_dag.engine.run",
     "arlo_dag.blocks.pipeline", "arlo_dag.blocks.metrics", "arlo_dag.units.environment", "arlo_dag.units.dataset"),
])
def test_engine_and_tuners_import_no_torch_sklearn_mushroom(modules):
    assert _heavy_after_import(*modules) == ""


@pytest.mark.slow
def test_the_spaces_import_mushroom_rl_when_first_built():
    code = ("import sys\nfrom arlo_dag.core import spaces\n"
            "assert not spaces.is_discrete(3) and 'mushroom_rl' not in sys.modules\n"
            "box = spaces.space_from_dict({'type': 'Box', 'low': [0.0], 'high': [1.0]})\n"
            "from mushroom_rl.utils.spaces import Box, Discrete\n"
            "assert isinstance(box, Box) and spaces.Box is Box and spaces.Discrete is Discrete\n"
            "assert spaces.is_discrete(spaces.make_discrete(3)) and not spaces.is_discrete(box)\n"
            "import arlo_dag\nassert arlo_dag.Box is Box\nprint('ok')\n")
    _prints_ok(code)


@pytest.mark.slow
def test_one_torch_thread_is_asked_for_without_importing_torch():
    """A worker asks for one torch thread before each trial: that alone imports no torch (it was 450 MiB per
    worker), and torch imported later, by a stage, starts with one thread; loaded already, it is set at once."""
    code = ("import os, sys\nos.environ.pop('OMP_NUM_THREADS', None)\n"
            "from arlo_dag.core.threads import use_one_torch_thread\n"
            "use_one_torch_thread(); use_one_torch_thread()\nassert 'torch' not in sys.modules\n"
            "import torch.nn\nassert torch.get_num_threads() == 1, torch.get_num_threads()\n"
            "torch.set_num_threads(2); use_one_torch_thread()\nassert torch.get_num_threads() == 1\nprint('ok')\n")
    _prints_ok(code)


def _prints_ok(code):
    """Run ``code`` in a fresh interpreter; it must print 'ok' (its asserts fail it otherwise)."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "ok", out.stderr


# -- whole commands, each in a fresh interpreter ----------------------------------------------------------------
LIBRARIES = ("torch", "sklearn", "mushroom_rl", "gymnasium", "mujoco", "xgboost", "catboost")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# what a command imported, printed at exit (after the command's own output)
_COMMAND = """
import atexit, sys
atexit.register(lambda: print("IMPORTED=" + ",".join(m for m in {libs!r} if m in sys.modules)))
from arlo_dag.app.cli import main
rc = main(sys.argv[1:])
sys.stdout.flush()
sys.exit(rc)
"""

SMALL_PIPELINE = '''
from tests.conftest import make_small_offline_pipeline
from stages import BaseCarOnHill
pipeline = make_small_offline_pipeline(n_samples=200, n_iterations=2)
env = BaseCarOnHill(obj_name="c", verbosity=0)
'''


def _imported_by(code, *argv, cwd):
    env = {**os.environ, "PYTHONPATH": ROOT}
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=300, cwd=cwd,
                         env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    line = [x for x in out.stdout.splitlines() if x.startswith("IMPORTED=")][-1]
    return out.stdout, {m for m in line.partition("=")[2].split(",") if m}


@pytest.fixture(scope="module")
def cached_store(tmp_path_factory):
    """A folder holding ``p.py`` (a small CarOnHill + FQI pipeline) and ``c``, the store of one run of it."""
    where = tmp_path_factory.mktemp("weight")
    (where / "p.py").write_text(SMALL_PIPELINE)
    stdout, _ = _imported_by(_COMMAND.format(libs=LIBRARIES), "run", "p.py", "--cache-dir", "c", "--run-dir", "r0",
                             "--no-progress", cwd=where)
    assert "0/5 stages from the cache" in stdout
    return where


@pytest.mark.slow
def test_help_and_cache_ls_import_no_library(cached_store):
    for argv in (("--help",), ("cache", "ls", "--cache-dir", "c"), ("cache", "size", "--cache-dir", "c")):
        code = _COMMAND.format(libs=LIBRARIES).replace("rc = main", "try:\n    rc = main").replace(
            "\nsys.stdout.flush()", "\nexcept SystemExit as exc:  # --help exits from argparse\n    rc = exc.code\n"
                                   "sys.stdout.flush()")
        stdout, imported = _imported_by(code, *argv, cwd=cached_store)
        assert imported == set(), (argv, imported)
        if argv[0] == "cache" and argv[1] == "ls":
            assert "5 entries" in stdout or "entries" in stdout


@pytest.mark.slow
def test_a_fully_cached_run_imports_only_what_the_pipeline_file_does(cached_store):
    """The loader, the keys and the cache lookups import no library of their own: a fully cached run imports
    what the pipeline file's own imports and objects do (here CarOnHill and FQI's policy: MushroomRL, whose
    package import loads torch, scikit-learn, gymnasium and mujoco), and nothing a stage would import only when
    it runs (XGBoost, CatBoost)."""
    file_only = ("import atexit, runpy, sys\n"
                 f"atexit.register(lambda: print('IMPORTED=' + ','.join(m for m in {LIBRARIES!r} if m in sys.modules)))\n"
                 "runpy.run_path('p.py')\n")
    _, by_file = _imported_by(file_only, cwd=cached_store)
    stdout, by_run = _imported_by(_COMMAND.format(libs=LIBRARIES), "run", "p.py", "--cache-dir", "c", "--run-dir",
                                  "r1", "--no-progress", cwd=cached_store)
    assert "5/5 stages from the cache" in stdout
    assert by_run == by_file, (by_run, by_file)
    assert not by_run & {"xgboost", "catboost"}


@pytest.mark.slow
def test_the_block_library_imports_its_libraries_per_name():
    """``import stages`` loads none of the libraries; a name loads its own module (data generation needs none of
    them), and the lazy table gives the very objects of the submodules."""
    code = ("import importlib, sys\nimport stages\n"
            f"libs = {LIBRARIES!r}\n"
            "assert not [m for m in libs if m in sys.modules], [m for m in libs if m in sys.modules]\n"
            "from stages import DataGenerationRandomUniformPolicy, DataPreparationIdentity, FeatureEngineeringIdentity\n"
            "assert not [m for m in libs if m in sys.modules], [m for m in libs if m in sys.modules]\n"
            "assert stages.DiscountedReward.__module__ == 'arlo_dag.blocks.metrics'\n"
            "for module, names in stages._NAMES.items():\n"
            "    mod = importlib.import_module('stages.' + module)\n"
            "    assert set(names) <= set(dir(mod)), module\n"
            "    for name in names:\n"
            "        assert getattr(stages, name) is getattr(mod, name), name\n"
            "aggregates = ['environments.classic', 'environments.mujoco', 'data.generation', 'data.mepol',\n"
            "              'data.preparation', 'features.engineering', 'offline.model_generation_offline',\n"
            "              'online.model_generation_online', 'common.networks', 'metrics']\n"
            "public = {n for a in aggregates for n in importlib.import_module('stages.' + a).__all__}\n"
            "assert public | set(stages._ARLO_NAMES) == set(stages.__all__), public ^ set(stages.__all__)\n"
            "assert stages.online.dqn is sys.modules['stages.online.dqn']\n"
            "print('ok')\n")
    _prints_ok(code)
