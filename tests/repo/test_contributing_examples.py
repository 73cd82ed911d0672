"""CONTRIBUTING.md's smallest custom online and offline blocks run as they are written there, each as
a user's own file; and an empty subclass of a block base fails at construction naming what to add."""

import os
import re
import subprocess
import sys

import pytest

from arlo_dag import ArloTypeError, DiscountedReward

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _example(name):
    text = open(os.path.join(ROOT, "CONTRIBUTING.md"), encoding="utf-8").read()
    return re.search(rf"```python\n(# {name}.*?)```", text, re.S).group(1)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["my_online_block.py", "my_offline_block.py"])
def test_contributing_example_runs(tmp_path, name):
    path = tmp_path / name
    path.write_text(_example(name))
    env = {**os.environ, "ARLO_DAG_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")])}
    res = subprocess.run([sys.executable, str(path)], capture_output=True, text=True, timeout=300, cwd=str(tmp_path),
                         env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    float(res.stdout.strip().splitlines()[-1].split()[0])  # the printed evaluation


@pytest.mark.slow
def test_empty_subclass_names_what_to_implement():
    from stages import ModelGenerationMushroomOffline, ModelGenerationMushroomOnline

    class MyCustomModelGenBlock(ModelGenerationMushroomOnline):  # ARLO's "custom block" example
        pass

    class MyOfflineBlock(ModelGenerationMushroomOffline):
        pass

    metric = DiscountedReward(obj_name="m", n_episodes=1)
    with pytest.raises(ArloTypeError, match=r"'my_custom_block'.*stage_function = staticmethod.*default_algo_params"
                                            r".*n_epochs"):
        MyCustomModelGenBlock(eval_metric=metric, obj_name="my_custom_block")
    with pytest.raises(ArloTypeError, match=r"'off'.*stage_function = staticmethod"):
        MyOfflineBlock(eval_metric=metric, obj_name="off")


def test_online_subclass_without_loop_settings_names_them():
    from arlo_dag import Real
    from stages import ModelGenerationMushroomOnline
    from stages.online.gpomdp import gpomdp_stage

    class NoLoop(ModelGenerationMushroomOnline):
        stage_function = staticmethod(gpomdp_stage)

        def default_algo_params(self):
            return {"eps": Real(hp_name="eps", current_actual_value=0.1, obj_name="eps")}

    with pytest.raises(ArloTypeError, match=r"lacks the loop setting\(s\) \['n_epochs'.*default_loop_params"):
        NoLoop(eval_metric=DiscountedReward(obj_name="m", n_episodes=1), obj_name="no_loop")
