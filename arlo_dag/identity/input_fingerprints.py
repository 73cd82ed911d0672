"""Fingerprints of the run-time inputs a stage read, and the check that they still hold.

:mod:`arlo_dag.identity.observed` records what a stage reads while it runs; this module turns each read
into a JSON-able fingerprint (a file by size, ``mtime_ns`` and sha256; a folder by its names; an
environment variable by a digest of its value; a module by a digest of its source without comments,
formatting and docstrings; a library by ``name==version``) and checks a list of them against the
machine as it is now (:func:`check_inputs`).  A file whose size and ``mtime_ns`` are unchanged is
trusted without being read, as ``make`` and ccache do; otherwise its content decides.
"""

import ast
import hashlib
import os
import sys
from collections.abc import Iterable, Mapping
from typing import Any, TypeAlias

from arlo_dag.core.session import current_session
from arlo_dag.identity.code_identity import library_of

__all__ = ["check_inputs", "inputs_digest", "describe_input", "source_digest", "file_input", "listing_input",
           "module_input", "text_digest", "stat_of"]

_HASH_CHUNK = 1 << 20
#: One recorded input: a JSON-able dict with a ``'kind'`` (``file``, ``listing``, ``env``, ``module``,
#: ``library``) and what it names.
Input: TypeAlias = dict[str, Any]
#: ``(size, mtime_ns, file type)`` of a path (see :func:`stat_of`).
Stat: TypeAlias = tuple[int, int, int]


def stat_of(path: str) -> Stat | None:
    """``(size, mtime_ns, file type)`` of ``path`` (links followed), or None when it does not exist.

    Args:
        path (str): the path.
    """
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_size, st.st_mtime_ns, st.st_mode >> 12)


_FILE_DIGESTS = current_session().memo("identity.input_fingerprints.file_digests")  # (path, size, mtime_ns) -> sha256: a file is hashed once while it is unchanged


def _file_digest(path: str) -> str:
    """The sha256 of a file's bytes, remembered while its size and mtime hold.

    Raises:
        OSError: the file cannot be read.
    """
    stat = stat_of(path)
    memo_key = (path, stat[0], stat[1]) if stat is not None else None
    found: str | None = _FILE_DIGESTS.get(memo_key) if memo_key is not None else None
    if found is not None:
        return found
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            chunk = fh.read(_HASH_CHUNK)
            if not chunk:
                break
            h.update(chunk)
    digest = h.hexdigest()
    if memo_key is not None:
        _FILE_DIGESTS[memo_key] = digest
    return digest


def text_digest(value: str | None) -> str | None:
    """The sha256 of a text (an environment variable's value), None for None (unset).

    Args:
        value (str, None): the text (undecodable characters kept as surrogate escapes).
    """
    return None if value is None else hashlib.sha256(value.encode("utf-8", "surrogateescape")).hexdigest()


def file_input(path: str, stat: Stat | None) -> Input | None:
    """The fingerprint of a file read, or None for what is not a regular file (or cannot be read).

    Args:
        path (str): the absolute path.
        stat (tuple, None): its :func:`stat_of`; None: it did not exist.
    """
    if stat is None:
        return {"kind": "file", "path": path, "absent": True}
    size, mtime_ns, fmt = stat
    if fmt != 0o10:  # not a regular file (a directory opened with os.open, a FIFO): nothing to fingerprint
        return None
    try:
        digest = _file_digest(path)
    except OSError:
        return None
    return {"kind": "file", "path": path, "size": size, "mtime_ns": mtime_ns, "sha256": digest}


def listing_input(path: str) -> Input:
    """The fingerprint of a folder listed: a digest of its sorted names (``absent`` when it cannot be listed).

    Args:
        path (str): the absolute path.
    """
    try:
        names = sorted(os.listdir(path))
    except OSError:
        return {"kind": "listing", "path": path, "absent": True}
    return {"kind": "listing", "path": path, "digest": hashlib.sha256("\0".join(names).encode(
        "utf-8", "surrogateescape")).hexdigest()}


def _module_file(name: str) -> str | None:
    """The absolute file of a loaded module, None when it is not loaded or has no file."""
    mod = sys.modules.get(name)
    path = getattr(mod, "__file__", None) if mod is not None else None
    return os.path.abspath(path) if isinstance(path, str) else None


def module_input(name: str) -> Input | None:
    """The fingerprint of a loaded user module, by its file (None for a module without one).

    Args:
        name (str): the module's name.
    """
    path = _module_file(name)
    if path is None:
        return None  # no file (a namespace package, code made by exec): the static walk covers what it reaches
    return {"kind": "module", "name": name, "path": path, "digest": source_digest(path)}


_SOURCE_DIGESTS = current_session().memo("identity.input_fingerprints.source_digests")  # (path, size, mtime_ns) -> digest


def source_digest(path: str) -> str | None:
    """A digest of a module file: for Python source, of its syntax tree without docstrings (a comment,
    a blank line or a docstring does not change it); for anything else (a C extension), of its bytes;
    None when it cannot be read.

    Args:
        path (str): the file.
    """
    stat = stat_of(path)
    if stat is None:
        return None
    memo_key = (path, stat[0], stat[1])
    found: str | None = _SOURCE_DIGESTS.get(memo_key)
    if found is not None:
        return found
    try:
        if path.endswith(".py"):
            with open(path, "rb") as fh:
                tree = ast.parse(fh.read())
            digest = hashlib.sha256(ast.dump(_without_docstrings(tree)).encode()).hexdigest()
        else:
            digest = _file_digest(path)
    except (OSError, SyntaxError, ValueError):
        return None
    _SOURCE_DIGESTS[memo_key] = digest
    return digest


def _without_docstrings(tree: ast.Module) -> ast.Module:
    """``tree`` with the docstring of the module and of each function and class removed (in place)."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


# -- checking --------------------------------------------------------------------------------------------------
def inputs_digest(inputs: Iterable[Mapping[str, Any]]) -> str:
    """The digest of a list of recorded inputs (what tells two entries of one stage apart).

    Args:
        inputs (list[dict]): the recorded inputs (their ``size`` and ``mtime_ns`` are left out).
    """
    parts = []
    for item in inputs:
        parts.append({k: v for k, v in sorted(item.items()) if k not in ("size", "mtime_ns")})
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _still(item: Mapping[str, Any]) -> str | None:
    """``None`` when ``item`` holds now, else a sentence saying what changed."""
    kind = item.get("kind")
    if kind == "file":
        path = item["path"]
        stat = stat_of(path)
        if item.get("absent"):
            return None if stat is None else f"the file {path} now exists"
        if stat is None:
            return f"the file {path} is gone"
        if stat[0] == item["size"] and stat[1] == item["mtime_ns"]:
            return None
        try:
            same = _file_digest(path) == item["sha256"]
        except OSError:
            return f"the file {path} cannot be read"
        return None if same else f"the file {path} changed"
    if kind == "listing":
        now = listing_input(item["path"])
        return None if now == item else f"the folder {item['path']} lists other files"
    if kind == "env":
        value = os.environ.get(item["name"])
        if text_digest(value) == item["digest"]:
            return None
        if item["digest"] is None:
            return f"the environment variable {item['name']} is now set"
        return f"the environment variable {item['name']} {'is unset' if value is None else 'changed'}"
    if kind == "module":
        if source_digest(item["path"]) == item["digest"]:
            return None
        return f"the module {item['name']} ({item['path']}) changed"
    if kind == "library":
        top = item["name"]
        return None if library_of(top) == item["dist"] else f"the library {top} is no longer {item['dist']}"
    return f"an input of an unknown kind ({kind!r})"


def check_inputs(inputs: Iterable[Mapping[str, Any]]) -> str | None:
    """``None`` when every recorded input still holds, else a sentence naming the first that changed.

    Args:
        inputs (list[dict]): the recorded inputs (see :func:`describe_input`).
    """
    for item in inputs:
        why = _still(item)
        if why is not None:
            return why
    return None


def describe_input(item: Mapping[str, Any]) -> str:
    """One line for ``--explain`` and ``cache show``: the kind and what it names.

    Args:
        item (dict): one recorded input.
    """
    kind = item.get("kind")
    if kind in ("file", "listing"):
        what = "absent" if item.get("absent") else (f"{item.get('size')} B, sha256 {item['sha256'][:12]}"
                                                      if kind == "file" else f"names {item['digest'][:12]}")
        return f"{kind} {item['path']} ({what})"
    if kind == "env":
        return f"env {item['name']} ({'unset' if item['digest'] is None else 'sha256 ' + item['digest'][:12]})"
    if kind == "module":
        return f"module {item['name']} ({item['path']})"
    if kind == "library":
        return f"library {item['name']} ({item['dist']})"
    return repr(item)
