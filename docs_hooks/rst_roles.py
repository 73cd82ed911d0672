"""A griffe extension for the API pages: Sphinx cross-reference roles in docstrings read as code.

Many docstrings name other objects as Sphinx does (``:class:`~arlo_dag.engine.cache.Store```,
``:func:`resume_point```, ``:data:`MAX_VARIANTS```). mkdocstrings reads the docstrings as Google-style
Markdown, where such a role would show as its raw markup. This extension rewrites each role, in the
copy griffe loads for the site (never in the code), as inline code: the target's last component when
it starts with ``~`` (Sphinx's short form), else the whole target.
"""

import re

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):`(~?)([^`<>]+?)`")


def _as_code(match):
    short, target = match.group(1), match.group(2).strip()
    return f"`{target.rsplit('.', 1)[-1] if short else target}`"


class RstRolesAsCode(griffe.Extension):
    """Rewrite Sphinx roles in every docstring griffe loads (see the module docstring)."""

    def on_object(self, *, obj, loader, **kwargs):
        if obj.docstring is not None and ":`" in obj.docstring.value:
            obj.docstring.value = _ROLE.sub(_as_code, obj.docstring.value)
