"""Library attributes that user modules replace when they are imported (monkeypatching).

Library code is identified by its distribution's name and version, so a user module that, at import
time, assigns to an attribute of an imported library module or class (``np.mean = fast_mean``,
``sklearn.tree.DecisionTreeRegressor.fit = my_fit``, ``setattr(mushroom_rl.core.Core, 'learn', f)``)
changes what that library does without changing its identity.  :func:`library_patches` finds such
assignments in the source of every user module loaded in the process (at the top level of the
module, also inside ``if``/``try``/``with`` blocks there), and every stage's key then holds the value
each patched attribute has now (a user function by its code and all it reaches).

A patch made inside a function called at import time, or by code with no source file, is not found:
see the cache documentation's known limits.
"""

import ast
import os
import sys
import types
from collections.abc import Iterable, Iterator

from arlo_dag.core.session import current_session
from arlo_dag.identity.code_identity import library_of

__all__ = ["Patch", "library_patches", "patches_in_source"]

_FOUND = current_session().memo("identity.patches.found")  # (path, size, mtime_ns) -> tuple of (line, dotted target, attribute)
_MISSING = object()


class Patch:
    """One library attribute replaced at import time.

    Attributes:
        where (str): ``module:line`` of the assignment; target (str): the dotted attribute replaced.

    Args:
        where (str), target (str): as above.
        holder (object): the library module or class whose attribute is replaced.
        attr (str): the attribute's name.
    """

    __slots__ = ("where", "target", "_holder", "_attr")

    def __init__(self, where: str, target: str, holder: object, attr: str) -> None:
        self.where, self.target, self._holder, self._attr = where, target, holder, attr

    def value(self) -> object:
        """What the attribute holds now (None when it was removed)."""
        return getattr(self._holder, self._attr, None)


def _bindings(tree: ast.Module) -> set[str]:
    """The top-level names an ``import`` statement binds (``import a.b`` binds ``a``)."""
    names: set[str] = set()
    for node in _top_level(tree.body):
        if isinstance(node, ast.Import):
            for alias in node.names:
                names.add(alias.asname or alias.name.partition(".")[0])
        elif isinstance(node, ast.ImportFrom):
            for alias in node.names:
                if alias.name != "*":
                    names.add(alias.asname or alias.name)
    return names


def _top_level(body: Iterable[ast.stmt]) -> Iterator[ast.stmt]:
    """The statements of a module's top level, also those inside ``if`` / ``try`` / ``with`` blocks there."""
    for node in body:
        yield node
        if isinstance(node, (ast.If, ast.Try, ast.With)):
            for field in ("body", "orelse", "finalbody"):
                yield from _top_level(getattr(node, field, []) or [])
            for handler in getattr(node, "handlers", []) or []:
                yield from _top_level(handler.body)


def _dotted(expr: ast.expr) -> tuple[str, ...] | None:
    """``('a', 'b', 'c')`` for the expression ``a.b.c``, None for anything else."""
    parts: list[str] = []
    while isinstance(expr, ast.Attribute):
        parts.append(expr.attr)
        expr = expr.value
    if isinstance(expr, ast.Name):
        parts.append(expr.id)
        return tuple(reversed(parts))
    return None


def patches_in_source(source: str | bytes) -> tuple[tuple[int, tuple[str, ...], str], ...]:
    """``(line, dotted holder, attribute)`` of each import-time assignment to an attribute of an imported
    name found in ``source``.

    Args:
        source (str or bytes): Python source.

    Raises:
        SyntaxError / ValueError: ``source`` does not parse.
    """
    tree = ast.parse(source)
    bound = _bindings(tree)
    found: list[tuple[int, tuple[str, ...], str]] = []
    for node in _top_level(tree.body):
        targets: list[ast.expr] = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            targets = [node.target]
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Call) and isinstance(node.value.func, ast.Name) \
                and node.value.func.id == "setattr" and len(node.value.args) >= 2 \
                and isinstance(node.value.args[1], ast.Constant) and isinstance(node.value.args[1].value, str):
            holder = _dotted(node.value.args[0])
            if holder is not None and holder[0] in bound:
                found.append((node.lineno, holder, node.value.args[1].value))
            continue
        for target in targets:
            if isinstance(target, ast.Attribute):
                holder = _dotted(target.value)
                if holder is not None and holder[0] in bound:
                    found.append((node.lineno, holder, target.attr))
    return tuple(found)


def _patches_in_file(path: str) -> tuple[tuple[int, tuple[str, ...], str], ...]:
    """:func:`patches_in_source` of a file, remembered while its size and mtime hold (``()`` when unreadable)."""
    try:
        st = os.stat(path)
    except OSError:
        return ()
    memo_key = (path, st.st_size, st.st_mtime_ns)
    found: tuple[tuple[int, tuple[str, ...], str], ...] | None = _FOUND.get(memo_key)
    if found is None:
        try:
            with open(path, "rb") as fh:
                found = patches_in_source(fh.read())
        except (OSError, SyntaxError, ValueError):
            found = ()
        _FOUND[memo_key] = found
    return found


def _is_library_object(obj: object) -> bool:
    if isinstance(obj, types.ModuleType):
        return library_of(obj.__name__) is not None
    if isinstance(obj, type):
        return library_of(obj.__module__) is not None
    return False


def library_patches() -> list[Patch]:
    """The :class:`Patch` of every library attribute replaced at import time by a loaded user module."""
    out = []
    for name, mod in sorted(list(sys.modules.items()), key=lambda kv: kv[0]):
        path = getattr(mod, "__file__", None) if mod is not None else None
        if not isinstance(path, str) or not path.endswith(".py") or library_of(name) is not None:
            continue
        for line, holder_path, attr in _patches_in_file(path):
            holder = mod.__dict__.get(holder_path[0], _MISSING)
            for part in holder_path[1:]:
                holder = getattr(holder, part, _MISSING)
            if holder is _MISSING or not _is_library_object(holder):
                continue
            target = f"{getattr(holder, '__name__', '?')}.{attr}"
            out.append(Patch(f"{name}:{line}", target, holder, attr))
    return out
