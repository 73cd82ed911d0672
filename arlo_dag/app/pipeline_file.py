"""Loading pipeline files: Python modules that define what ``python -m arlo_dag run`` runs.

A pipeline file defines, at module level:

- ``pipeline``: an :class:`~arlo_dag.blocks.pipeline.RLPipeline` (or any :class:`~arlo_dag.engine.block.Block`), or
  ``pipelines``: a dict ``{name: pipeline}`` run one after another (e.g. a pipeline and its swap);
- ``env`` (a BaseEnvironment or EnvSpec) and/or ``train_data`` (a TabularDataSet): its inputs;
- optionally ``tuner``: an object with ``tune(...)`` run instead of the pipelines (see the tuners).
"""

from __future__ import annotations

import importlib.util
import os
import sys
from dataclasses import dataclass, field

import cloudpickle

from arlo_dag.core.errors import PipelineFileError
from arlo_dag.engine.block import Block

__all__ = ["PipelineFile", "load_pipeline_file", "load_default_pipeline", "default_pipeline_path"]

_CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@dataclass
class PipelineFile:
    """What a pipeline file defines."""

    path: str
    module: object
    pipelines: dict = field(default_factory=dict)
    env: object = None
    train_data: object = None
    tuner: object = None


def _from_module(module, path):
    tuner = getattr(module, "tuner", None)
    pipelines = getattr(module, "pipelines", None)
    single = getattr(module, "pipeline", None)
    if pipelines is None and single is not None:
        pipelines = {getattr(single, "obj_name", "pipeline"): single}
    if pipelines is None and tuner is None:
        raise PipelineFileError(f"Pipeline file {path!r} defines no 'pipeline', 'pipelines' or 'tuner'.")
    pipelines = pipelines or {}
    if not isinstance(pipelines, dict):
        raise PipelineFileError(f"Pipeline file {path!r}: 'pipelines' must be a dict of name -> pipeline.")
    for name, p in pipelines.items():
        if not isinstance(p, Block):
            raise PipelineFileError(f"Pipeline file {path!r}: '{name}' is a {type(p).__name__}, not a pipeline/block.")
    return PipelineFile(path=path, module=module, pipelines=pipelines, env=getattr(module, "env", None),
                        train_data=getattr(module, "train_data", None), tuner=tuner)


def load_pipeline_file(path: str) -> PipelineFile:
    """Import the pipeline file at ``path`` and return a :class:`PipelineFile`.

    The file's folder is put first on ``sys.path`` (as ``python FILE`` does), so the file may import
    a module beside it.  The module, and the modules it imported from that folder, are registered
    for pickling by value, so their classes and functions reach Dask workers.

    Raises:
        PipelineFileError: the file does not exist, fails to import, or defines no pipeline.
    """
    path = os.path.abspath(path)
    if not os.path.isfile(path):
        raise PipelineFileError(f"Pipeline file {path!r} does not exist.")
    name = "arlo_pipeline_" + os.path.splitext(os.path.basename(path))[0].replace("-", "_")
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PipelineFileError(f"Pipeline file {path!r} is not a Python file.")
    module = importlib.util.module_from_spec(spec)
    folder = os.path.dirname(path)
    if folder not in sys.path:
        sys.path.insert(0, folder)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        sys.modules.pop(name, None)
        raise PipelineFileError(f"Pipeline file {path!r} failed to import: {type(exc).__name__}: {exc}") from exc
    cloudpickle.register_pickle_by_value(module)
    for sibling in _modules_beside(folder):
        cloudpickle.register_pickle_by_value(sibling)
    return _from_module(module, path)


def _modules_beside(folder):
    """The imported top-level modules whose file lies directly in ``folder`` (a pipeline file's
    neighbours; packages beside it are left as they are, being importable by their name)."""
    out = []
    for mod in list(sys.modules.values()):
        file = getattr(mod, "__file__", None)
        if (file and "." not in mod.__name__ and os.path.basename(file) != "__init__.py"
                and os.path.dirname(os.path.abspath(file)) == folder):
            out.append(mod)
    return out


def default_pipeline_path() -> str:
    """The path of the default pipeline file: ``$ARLO_DAG_DEFAULT_PIPELINE``, else ``pipelines/default.py``
    of the checkout this package runs from (arlo_dag itself never imports the example files)."""
    return os.environ.get("ARLO_DAG_DEFAULT_PIPELINE") or os.path.join(_CHECKOUT, "pipelines", "default.py")


def load_default_pipeline() -> PipelineFile:
    """Load the default pipeline file (see :func:`default_pipeline_path`).

    Raises:
        PipelineFileError: the file is missing (e.g. a non-editable install: pass a FILE to ``run``).
    """
    path = default_pipeline_path()
    if not os.path.isfile(path):
        raise PipelineFileError(f"The default pipeline file {path!r} does not exist: pass a pipeline FILE to 'run', "
                                f"or set ARLO_DAG_DEFAULT_PIPELINE.")
    return load_pipeline_file(path)
