"""The lazy public face of a package (PEP 562): names load from their modules on first use.

A package's ``__init__`` lists the names it offers and the module defining each; nothing is imported
until a name is read, so importing the package stays light (no torch, MushroomRL, Dask or Optuna).
A name that moved to another package may keep resolving with a :class:`DeprecationWarning` that says
where it lives now; such a name is left out of ``__all__`` and ``dir()``.

Usage, in a package's ``__init__.py``::

    __all__, __getattr__, __dir__ = lazy_face(globals(), {"arlo_dag.engine.dag": ["Plan"]},
                                              moved={"Old": "arlo_dag.engine"})

The two hooks are plain functions (closures over name tables), so the hasher, which hashes a
module's ``__getattr__`` when a stage reads a name through it, sees small, hashable code.
"""

import importlib
import warnings
from collections.abc import Callable, Mapping, MutableMapping, Sequence

__all__ = ["lazy_face"]


def lazy_face(namespace: MutableMapping[str, object], exports: Mapping[str, Sequence[str]],
              moved: Mapping[str, str] | None = None, modules: Mapping[str, str] | None = None,
              ) -> tuple[list[str], Callable[[str], object], Callable[[], list[str]]]:
    """The ``__all__``, ``__getattr__`` and ``__dir__`` of a package whose names load on first use.

    Args:
        namespace: the package's ``globals()``; a name read once is stored there, so later reads skip
            ``__getattr__``.
        exports: module name -> the public names that module defines (they make ``__all__``).
        moved: a name no longer offered here -> the module (package face) to import it from now; reading
            it here warns with :class:`DeprecationWarning` naming that module, and gives its value.
            Default: none.
        modules: short name -> module, for submodules offered under a short name (``pkg.metrics``).
            Default: none.

    Returns:
        ``(names, getattr_hook, dir_hook)``: the public names, in the order given, and the two
        module-level hooks.  ``getattr_hook`` raises :class:`AttributeError` for any other name.
    """
    package = str(namespace.get("__name__"))
    where = {name: module for module, names in exports.items() for name in names}
    old = dict(moved or {})
    short = dict(modules or {})

    def __getattr__(name: str) -> object:
        module = where.get(name)
        if module is not None:
            value = getattr(importlib.import_module(module), name)
        elif name in short:
            value = importlib.import_module(short[name])
        elif name in old:
            warnings.warn(f"{package}.{name} has moved: import it from {old[name]} "
                          f"(from {old[name]} import {name})", DeprecationWarning, stacklevel=2)
            return getattr(importlib.import_module(old[name]), name)  # not stored: every read warns
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where) | set(short))

    return list(where), __getattr__, __dir__
