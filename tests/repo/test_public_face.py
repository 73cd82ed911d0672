"""The package faces: the top level holds what a pipeline file is written with, the machinery lives in
``arlo_dag.engine``, ``arlo_dag.identity``, ``arlo_dag.tuners``, ``arlo_dag.units`` and ``arlo_dag.blocks``,
and a name moved off the top level still resolves there with a DeprecationWarning naming its new home."""

import importlib
import warnings

import pytest

import arlo_dag

FACES = ["arlo_dag", "arlo_dag.engine", "arlo_dag.identity", "arlo_dag.tuners", "arlo_dag.units", "arlo_dag.blocks",
         "arlo_dag.app"]
MOVED = sorted(arlo_dag._MOVED.items())


@pytest.mark.parametrize("face", FACES)
def test_every_name_of_a_face_resolves_and_is_listed(face):
    module = importlib.import_module(face)
    assert module.__doc__ and module.__all__
    for name in module.__all__:
        assert getattr(module, name) is not None, f"{face}.{name}"
        assert name in dir(module)


@pytest.mark.parametrize("name,home", MOVED)
def test_moved_name_warns_and_gives_its_new_homes_value(name, home):
    assert name in importlib.import_module(home).__all__
    assert name not in arlo_dag.__all__ and name not in dir(arlo_dag)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        value = getattr(arlo_dag, name)
    assert value is getattr(importlib.import_module(home), name)
    assert [w.category for w in caught] == [DeprecationWarning]
    assert f"from {home} import {name}" in str(caught[0].message)
    assert caught[0].filename == __file__  # points at the line that read it


def test_top_level_keeps_what_a_pipeline_file_uses_and_drops_the_engine_internals():
    for name in ("Real", "Integer", "Categorical", "TabularDataSet", "EnvSpec", "Box", "Discrete", "DataGeneration",
                 "OfflineRLPipeline", "DiscountedReward", "TunerOptuna", "AutoRLPipeline", "LoadSameEnv", "Logger",
                 "load", "ArloError", "Store", "stage", "BlockOutput", "Capabilities", "SerialExecutor",
                 "DaskExecutor", "load_tuning", "__version__"):
        assert name in arlo_dag.__all__, name
    for name in ("compile_plan", "NodeSpec", "hash_value", "TrialPool", "tuner_stage", "build_env"):
        assert name not in arlo_dag.__all__, name


def test_unknown_names_raise_attribute_error():
    for face in FACES:
        with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
            importlib.import_module(face).no_such_name  # noqa: B018
