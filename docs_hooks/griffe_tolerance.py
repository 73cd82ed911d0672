"""MkDocs hook: griffe's complaints about a docstring's *layout* are shown, not fatal.

The code's docstrings are Google style ("Args:", "Returns:", "Raises:") but many write several
arguments on one line ("obj_name (str), seeder (int, 2), and the unit arguments"), which griffe cannot
split into "name: description" pairs.  It then warns, and `mkdocs build --strict` would fail although
the rendered text is still right.  This hook turns exactly those warnings into info messages (still
printed with `mkdocs build -v`); every other warning (a broken link, a missing page, an object that
cannot be found) still fails the strict build.
"""

import logging
import re

# griffe's messages about a section it could not split, or about its indentation
_LAYOUT = re.compile(r"Failed to get '[^']*' pair from|Confusing indentation|Empty \w+ section|"
                     r"Could not parse .* in \w+ section|Possible (misplaced|unknown) section")


class _LayoutToInfo(logging.Filter):
    """Lower griffe's docstring-layout warnings to INFO; let every other record through unchanged."""

    def filter(self, record):
        if record.levelno == logging.WARNING and _LAYOUT.search(record.getMessage()):
            record.levelno, record.levelname = logging.INFO, "INFO"
        return True


def on_startup(command, dirty):
    """Install the filter on the logger that mkdocstrings gives griffe (``mkdocs.plugins.griffe``)."""
    logger = logging.getLogger("mkdocs.plugins.griffe")
    if not any(isinstance(f, _LayoutToInfo) for f in logger.filters):
        logger.addFilter(_LayoutToInfo())
