"""Importing the engine and the tuners loads none of torch, scikit-learn, MushroomRL (issue 11).

A Dask worker that unpickles a trial imports ``arlo_dag.tuners`` and ``arlo_dag.engine``; were they to
import MushroomRL (whose package import loads torch, scikit-learn, gymnasium, mujoco and OpenCV), each
worker would grow from ~60 MiB to ~470 MiB whatever its stages do.  Each check runs in a fresh
interpreter, since the test process has imported all of them already.
"""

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


@pytest.mark.parametrize("modules", [
    ("arlo_dag.engine",),
    ("arlo_dag.tuners",),
    ("arlo_dag.tuners.base", "arlo_dag.tuners.trials", "arlo_dag.engine.executor", "arlo_dag.engine.run",
     "arlo_dag.blocks.pipeline", "arlo_dag.blocks.metrics", "arlo_dag.units.environment", "arlo_dag.units.dataset"),
])
def test_engine_and_tuners_import_no_torch_sklearn_mushroom(modules):
    assert _heavy_after_import(*modules) == ""


def test_the_spaces_import_mushroom_rl_when_first_built():
    code = ("import sys\nfrom arlo_dag.core import spaces\n"
            "assert not spaces.is_discrete(3) and 'mushroom_rl' not in sys.modules\n"
            "box = spaces.space_from_dict({'type': 'Box', 'low': [0.0], 'high': [1.0]})\n"
            "from mushroom_rl.utils.spaces import Box, Discrete\n"
            "assert isinstance(box, Box) and spaces.Box is Box and spaces.Discrete is Discrete\n"
            "assert spaces.is_discrete(spaces.make_discrete(3)) and not spaces.is_discrete(box)\n"
            "import arlo_dag\nassert arlo_dag.Box is Box\nprint('ok')\n")
    _prints_ok(code)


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
