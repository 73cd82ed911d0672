"""Which installed distributions provide a top-level module, and their versions, remembered across processes.

A library module is identified by its distribution's name and version (see
:func:`arlo_dag.identity.code_identity.library_of`).  Finding them with ``importlib.metadata`` means reading
the metadata of every installed distribution (``packages_distributions()``: each one's ``METADATA``, and the
``RECORD`` of those without a ``top_level.txt``), about 0.3-0.5 s here, paid by every process that builds a
key: each command, each Dask worker.

The answers depend only on what is installed where Python looks, so they are kept in a small JSON file
under ``$XDG_CACHE_HOME/arlo_dag`` (``~/.cache/arlo_dag``; ``$ARLO_DAG_DIST_CACHE`` names another
directory, ``off`` keeps nothing) named after a digest of that installation: the interpreter and, in the order of ``sys.path``, each of
its directories with its ``*.dist-info`` / ``*.egg-info`` entries and their modification times.
Installing, removing, upgrading or reinstalling a distribution adds, removes or rewrites such an entry, so
it names another file and the answers are read afresh.  A file that cannot be read or written is passed
over (the answers are then computed, as without it).
"""

import hashlib
import importlib.metadata
import json
import os
import sys
import tempfile
from collections.abc import Callable

from arlo_dag.core.session import MemoDict, current_session

__all__ = ["distribution_names", "distribution_version", "distribution_files_digest", "record_digest",
           "installation_digest", "user_cache_home"]

_INFO_SUFFIXES = (".dist-info", ".egg-info")
# in the cache file's name: a file written while the answers meant something else is not read (2: the RECORD
# digest leaves out the lines that say where a distribution was installed)
_FILE_FORMAT = "2"
_STATE = current_session().memo("identity.distributions.state")  # "file": path or None, "dists": {top: [names]} or None, "versions": {name: version}


def installation_digest() -> str:
    """A digest of what ``importlib.metadata`` can see: the interpreter and, in the order of ``sys.path``,
    each entry that holds distribution metadata (``*.dist-info``, ``*.egg-info``, with their mtimes) or is a
    file (a zip archive).  Entries without metadata (a script's folder) are left out: they add no
    distribution.

    Returns:
        str: a sha256 hex digest.
    """
    parts = [sys.executable, sys.version]
    for entry in sys.path:
        try:
            with os.scandir(entry or ".") as it:
                infos = sorted((e.name, e.stat(follow_symlinks=False).st_mtime_ns) for e in it
                               if e.name.endswith(_INFO_SUFFIXES))
        except NotADirectoryError:  # a zip archive
            try:
                infos = [("<file>", os.stat(entry).st_mtime_ns)]
            except OSError:
                infos = []
        except OSError:  # gone
            infos = []
        if infos:
            parts.append(f"{entry}\0{infos!r}")
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def user_cache_home() -> str:
    """The user's cache folder: ``$XDG_CACHE_HOME``, or ``~/.cache`` when that is unset or empty."""
    return os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")


def _cache_file() -> str | None:
    """The file the answers are kept in (None when ``$ARLO_DAG_DIST_CACHE`` is ``off``)."""
    where = os.environ.get("ARLO_DAG_DIST_CACHE")
    if where == "off":
        return None
    if not where:
        where = os.path.join(user_cache_home(), "arlo_dag")
    return os.path.join(where, f"distributions-{_FILE_FORMAT}-{installation_digest()[:24]}.json")


def _state() -> MemoDict:
    """The answers of this process, read from the cache file on first use."""
    if not _STATE:
        path = _cache_file()
        saved = {}
        if path is not None:
            try:
                with open(path) as fh:
                    saved = json.load(fh)
            except (OSError, ValueError):
                saved = {}
        _STATE.update(file=path, dists=saved.get("dists"), versions=dict(saved.get("versions") or {}),
                      records=dict(saved.get("records") or {}))
    return _STATE


def _save(state: MemoDict) -> None:
    """Write the answers found so far (called when one was added); a file that cannot be written is passed over.

    Args:
        state (MemoDict): what :func:`_state` returned.
    """
    if state["file"] is None:
        return
    folder = os.path.dirname(state["file"])
    try:
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".distributions-")
        with os.fdopen(fd, "w") as fh:
            json.dump({"dists": state["dists"], "versions": state["versions"], "records": state["records"]}, fh)
        os.replace(tmp, state["file"])
    except OSError:  # a read-only home: the answers are simply not kept
        pass


def distribution_names(top: str) -> list[str]:
    """The sorted names of the distributions that provide the top-level module ``top`` (``[]`` when none
    does, e.g. a module of the standard library), as ``importlib.metadata.packages_distributions()`` says.

    Args:
        top (str): a top-level module name (``'numpy'``).
    """
    state = _state()
    if state["dists"] is None:
        try:
            state["dists"] = {k: sorted(set(v)) for k, v in importlib.metadata.packages_distributions().items()}
        except Exception:  # noqa: BLE001 - broken metadata: every module falls back to its own name
            state["dists"] = {}
        _save(state)
    return list(state["dists"].get(top, ()))


def _remembered(table: str, name: str, find: Callable[[str], str]) -> str:
    """``find(name)``, remembered under ``name`` in the answers' ``table`` (and saved when it is new)."""
    state = _state()
    answers = state[table]
    if name not in answers:
        answers[name] = find(name)
        _save(state)
    answer: str = answers[name]
    return answer


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except Exception:  # noqa: BLE001 - no metadata: the name alone
        return "?"


def _names_where_not_what(path: str) -> bool:
    """Whether a ``RECORD`` line's ``path`` says where the distribution was installed rather than what it is.

    A file outside the distribution's own folders (``../../../bin/f2py``, a console script, whose first line
    names the interpreter of the environment it was installed into) and ``direct_url.json`` (the place it was
    installed from) differ between two installs of the same files in two environments.
    """
    return path.startswith("../") or path.endswith(".dist-info/direct_url.json")


def record_digest(record: str) -> str:
    """A short digest of the text of a ``RECORD`` file, ``''`` for an empty one: its lines, less those that
    only say where it was installed (:func:`_names_where_not_what`), so that one wheel installed in two
    environments (a checkout's virtualenv, a Dask worker's own) has one digest.

    Args:
        record (str): the file's text (``path,hash,size`` lines).
    """
    lines = [line for line in record.splitlines() if line and not _names_where_not_what(line.split(",", 1)[0])]
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()[:12] if lines else ""


def _record_digest(name: str) -> str:
    try:
        record = importlib.metadata.distribution(name).read_text("RECORD") or ""
    except Exception:  # noqa: BLE001 - no metadata: the version alone
        record = ""
    return record_digest(record)


def distribution_version(name: str) -> str:
    """``importlib.metadata.version(name)``, or ``'?'`` when the distribution has no metadata.

    Args:
        name (str): a distribution name (``'numpy'``).
    """
    return _remembered("versions", name, _version)


def distribution_files_digest(name: str) -> str:
    """A short digest of the distribution's ``RECORD`` (the list of its files with their hashes, see
    :func:`record_digest`), ``''`` when it has none: a package reinstalled with other code under the same
    version has another one; the same files installed in another environment have the same one.

    Args:
        name (str): a distribution name.
    """
    return _remembered("records", name, _record_digest)
