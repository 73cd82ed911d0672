"""Lazy submodules for the packages of the block library (PEP 562): ``stages.online.dqn`` imports
``stages.online.dqn`` on first use, so ``import stages.online`` alone imports none of its modules."""

import importlib

__all__ = ["submodule_getattr"]


def submodule_getattr(package):
    """A module ``__getattr__`` that imports the submodule ``package.<name>`` on first use.

    Args:
        package (str): the package's ``__name__``.

    Returns:
        callable: ``__getattr__(name)``; it raises AttributeError when ``package.<name>`` is no module.
    """

    def __getattr__(name):
        if not name.startswith("_"):
            try:
                return importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
