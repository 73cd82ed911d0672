"""``run --cluster MODULE:FACTORY``: run on any ``distributed`` cluster object a function of yours makes.

``FACTORY`` is a function (or any callable, a dotted name inside ``MODULE`` allowed) called with no
arguments; it returns a cluster object ``distributed.Client`` takes (``LocalCluster``,
``dask_jobqueue.SLURMCluster``, ``dask_kubernetes.operator.KubeCluster``...) or a ``distributed.Client``
itself.  ``MODULE`` is a module name importable from the current directory, or the path of a ``.py``
file.  The run closes the cluster (and the client) when it ends.  The guide: ``docs/clusters.md``.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from typing import Any

from arlo_dag.core.errors import ArloTypeError, ArloValueError

__all__ = ["load_cluster"]


def _module(name):
    if name.endswith(".py") or os.sep in name:
        path = os.path.abspath(name)
        if not os.path.isfile(path):
            raise ArloValueError(f"--cluster: the file {path!r} does not exist.")
        spec = importlib.util.spec_from_file_location(f"arlo_cluster_{os.path.basename(path)[:-3]}", path)
        if spec is None or spec.loader is None:
            raise ArloValueError(f"--cluster: {path!r} is not a Python file.")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # as `python -m` does: a module beside the command
    return importlib.import_module(name)


def load_cluster(spec: str) -> Any:
    """Import ``MODULE``, call its ``FACTORY`` and return what it made.

    Args:
        spec (str): ``'MODULE:FACTORY'``, e.g. ``'my_clusters:slurm'`` or ``'clusters.py:make'``.

    Returns:
        object: the cluster object (or ``distributed.Client``) the factory returned.

    Raises:
        ArloValueError: ``spec`` is not ``MODULE:FACTORY``, the module cannot be imported, it has no such
            callable, or the factory raised (its error is named).
        ArloTypeError: the factory returned something that is neither a cluster (no ``scheduler_address``)
            nor a ``Client``.
    """
    module_name, colon, factory_name = (spec or "").rpartition(":")
    if not colon or not module_name or not factory_name:
        raise ArloValueError(f"--cluster must be MODULE:FACTORY (e.g. my_clusters:slurm), got {spec!r}.")
    try:
        target = _module(module_name)
    except ArloValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - reported with the module's name
        raise ArloValueError(f"--cluster {spec!r}: importing {module_name!r} failed: {type(exc).__name__}: "
                             f"{exc}") from exc
    factory = target
    for part in factory_name.split("."):
        factory = getattr(factory, part, None)
    if not callable(factory):
        raise ArloValueError(f"--cluster {spec!r}: {module_name!r} has no callable {factory_name!r}.")
    try:
        made = factory()
    except Exception as exc:  # noqa: BLE001 - reported with the factory's name
        raise ArloValueError(f"--cluster {spec!r}: the factory raised {type(exc).__name__}: {exc}") from exc
    is_client = hasattr(made, "submit") and hasattr(made, "nthreads")
    if not is_client and not hasattr(made, "scheduler_address"):
        raise ArloTypeError(f"--cluster {spec!r}: the factory returned a {type(made).__name__}, not a distributed "
                            "cluster object (with a scheduler_address) or a distributed.Client.")
    return made
