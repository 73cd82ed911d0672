"""The command line, ``arlo-dag`` / ``python -m arlo_dag``: :func:`main` parses the arguments and runs a
subcommand (``run`` a pipeline file with overrides, ``export`` a result, ``cache`` maintenance).

Loaded on first use (PEP 562), like the other package faces.
"""

from arlo_dag.core.lazy_exports import lazy_face

# module -> the public names it defines
_EXPORTS = {"arlo_dag.app.cli": ["main"]}

__all__, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS)
