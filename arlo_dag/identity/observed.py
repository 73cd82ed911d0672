"""Inputs a stage reads while it runs, recorded as it runs and checked again before a hit.

The static key (:mod:`arlo_dag.identity.hashing`) covers the code a stage reaches and the values it is
given.  What a stage reads at run time from outside Python — a file, an environment variable, a
module imported by a computed name — is recorded here while the stage runs, the way ``gcc -MD``
writes a depfile and ccache keeps a manifest per entry:

- **files opened for reading**, seen by an audit hook (:func:`sys.addaudithook`) on the ``open``
  event, which ``open``, ``io.open``, ``os.open``, ``np.load``, ``pd.read_csv``, ``torch.load``,
  ``json.load(open(...))`` and ``yaml.safe_load(open(...))`` all raise; also directory listings
  (``os.listdir``, ``os.scandir``, ``glob``).  A file is fingerprinted by its size, ``mtime_ns``
  and content digest: a later check that finds the same size and ``mtime_ns`` trusts them; a
  touched file whose bytes did not change still matches.  Left out: the store's own files, the
  standard library and installed distributions (identified by name and version), Python source
  and bytecode (the code walk covers code), ``/proc``, ``/sys``, ``/dev`` and the user's cache
  folder (``$XDG_CACHE_HOME`` or ``~/.cache``), and files the stage itself wrote;
- **environment variables read** (``os.environ[...]``, ``.get``, ``os.getenv``, ``in``), through a
  recording subclass that :data:`os.environ` takes for the duration of the stage (its class is
  swapped, so ``from os import environ`` is recorded too), each with a digest of its value or
  "absent".  Iterating the whole environment records every variable.  Only reads made by user code
  count: a library reading its own settings (torch's compiler reading its ``TORCHINDUCTOR_*``
  variables when it is first imported, ``getpass`` reading ``USER``) is identified with that
  library, by version, and the engine's own settings (``ARLO_DAG_*``, and any variable the
  framework itself reads) never change a result;
- **modules imported while the stage runs** (the ``import`` audit event): a user module (any
  module that is not part of the standard library or an installed distribution: a file beside the
  pipeline, an editable install, a C extension the user builds) by a digest of its source with
  comments, formatting and docstrings left out (a C extension by its bytes); a library by
  ``name==version``.  Modules the static walk already covers are left out, so an edit to one of
  their functions that the stage never reaches still hits.  A stage whose code looks a module or
  name up in a way the walk cannot resolve (``importlib.import_module(name)`` with a computed
  name, ``eval`` of a computed string) also records every user module loaded when it ends.

Recording is process-wide while a stage runs: reads from other threads of the process (a Dask
worker's, a library's thread pool) are recorded too, which can only add inputs, never hide one.
Reads made by child processes or by C code that opens files itself (HDF5, Arrow's native
readers) are not seen: see the cache documentation's known limits.

:class:`Recording` is used by the engine (:mod:`arlo_dag.engine.node_run`); the fingerprints, and
:func:`check_inputs`, which re-checks a recorded list against the machine as it is now, are in
:mod:`arlo_dag.identity.input_fingerprints`.
"""

import importlib.metadata
import os
import sys
import threading
import types
from collections.abc import Iterable, Iterator, Mapping
from typing import Any, Literal

from arlo_dag.identity.code_identity import _LIB_DIRS, is_library_file, library_of
from arlo_dag.identity.distributions import user_cache_home
from arlo_dag.identity.input_fingerprints import (
    Input,
    Stat,
    check_inputs,
    describe_input,
    file_input,
    inputs_digest,
    listing_input,
    module_input,
    stat_of,
    text_digest,
)

__all__ = ["Recording", "check_inputs", "inputs_digest", "describe_input", "UnstableInput"]

_ENGINE_ENV_PREFIX = "ARLO_DAG_"
_SOURCE_SUFFIXES = (".py", ".pyc", ".pyo")
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_TRUNC
_FRAMEWORK = "arlo_dag"  # its own modules: what of them a stage uses is reached by the static walk
_PYTHON_PREFIXES = ("cpython-", "pypy-")
_MAIN_NAMES = frozenset({"__main__", "__mp_main__"})  # the script: the static walk covers what a stage reaches of it


class UnstableInput(Exception):
    """A file the stage read changed while the stage ran: its output matches no state of the file."""


def _excluded_prefixes(extra: Iterable[str] = ()) -> tuple[str, ...]:
    """The folders whose files are never inputs: libraries, ``/proc``, ``/sys``, ``/dev``, the user's cache
    folder, the interpreter's prefixes and the ``extra`` ones (each ending with a separator)."""
    return tuple(sorted({*_LIB_DIRS, "/proc/", "/sys/", "/dev/", os.path.realpath(user_cache_home()) + os.sep,
                         os.path.realpath(sys.prefix) + os.sep, os.path.realpath(sys.base_prefix) + os.sep,
                         *(os.path.realpath(p) + os.sep for p in extra if p)}))


# -- the process-wide recorder ------------------------------------------------------------------------------
class _Recorder:
    """The recordings active in this process, the audit hook that feeds them and the environment swap.

    One instance per process (:data:`_RECORDER`): an audit hook cannot be removed once added, so it is
    added on first use and does nothing while no recording is active.
    """

    def __arlo_hash__(self) -> str:
        """What the hasher sees of the recorder: nothing (its state never changes a result)."""
        return "observed-inputs-recorder"

    def __init__(self) -> None:
        self.active: list[Recording] = []
        self.lock = threading.Lock()
        self.hooked = False
        self.environ_class: type | None = None

    def start(self, recording: "Recording") -> None:
        """Make ``recording`` active (adding the audit hook on first use, swapping ``os.environ``'s class)."""
        with self.lock:
            if not self.hooked:
                sys.addaudithook(self.audit)
                self.hooked = True
            if not self.active:
                self.environ_class = type(os.environ)
                if self.environ_class is not _RecordingEnviron:
                    os.environ.__class__ = _recording_environ_class(self.environ_class)
            self.active.append(recording)

    def stop(self, recording: "Recording") -> None:
        """Make ``recording`` inactive (putting ``os.environ``'s class back when it was the last one)."""
        with self.lock:
            if recording in self.active:
                self.active.remove(recording)
            if not self.active and self.environ_class is not None:
                os.environ.__class__ = self.environ_class
                self.environ_class = None

    def audit(self, event: str, args: tuple[Any, ...]) -> None:
        """The audit hook: hand the opens, moves, imports and listings it sees to the active recordings."""
        active = self.active
        if not active:
            return
        if event == "open":
            path, mode, flags = _audited_path(args[0]), args[1], args[2]
            if path is None:
                return
            if isinstance(mode, str):
                writing = any(c in mode for c in "wax+")
            else:
                writing = bool((flags or 0) & _WRITE_FLAGS)
            if not writing and _done_by_engine():
                return  # the store reading its own entries and settings: they are identified by their keys
            for rec in active:
                rec.note_open(path, writing)
        elif event in ("os.rename", "os.mkdir"):  # a file moved into place (an atomic write), a folder made
            target = _audited_path(args[1] if event == "os.rename" else args[0])
            if target is None:
                return
            for rec in active:
                rec.written.add(target)
        elif event == "import":
            for rec in active:
                rec.imports.add(args[0])
        elif event in ("os.listdir", "os.scandir"):
            path = _audited_path("." if args[0] is None else args[0])  # None: the working folder
            if path is None or _listed_to_import() or _done_by_engine():
                return
            for rec in active:
                rec.note_listing(path)

    def note_env(self, name: object, value: str | None) -> None:
        """Note that user code read the environment variable ``name`` (``value`` None: it was unset)."""
        if isinstance(name, str) and not name.startswith(_ENGINE_ENV_PREFIX) and _read_by_user_code():
            for rec in self.active:
                if name not in rec.env and name not in rec.env_written:
                    rec.env[name] = value

    def note_env_written(self, name: str) -> None:
        """Note that the environment variable ``name`` was set or removed (it is then not an input)."""
        for rec in self.active:
            rec.env_written.add(name)

    def note_env_iterated(self) -> None:
        """Note that user code iterated the whole environment (every variable is then an input)."""
        if not _read_by_user_code():
            return
        for rec in self.active:
            rec.env_iterated = True


_RECORDER = _Recorder()


def _audited_path(arg: object) -> str | None:
    """The absolute path an audit event names, or None for a file descriptor, no path or an undecodable one."""
    if isinstance(arg, int) or arg is None:
        return None
    try:
        return os.path.abspath(os.fsdecode(arg))  # type: ignore[arg-type]  # a TypeError says it is no path
    except (TypeError, ValueError):
        return None
# a distribution's metadata (its entry points, RECORD...) is identified with the distribution, by version
_METADATA_DIRS = (f".dist-info{os.sep}", f".egg-info{os.sep}")
_IMPORT_LISTERS = ("<frozen importlib._bootstrap", os.path.dirname(importlib.metadata.__file__) + os.sep)
_METADATA_BACKPORT = f"{os.sep}importlib_metadata{os.sep}"  # the PyPI backport of importlib.metadata


def _listed_to_import() -> bool:
    """True when a folder is listed by the import system (a finder filling its cache of a ``sys.path`` folder,
    as a module first imported inside a stage makes it) or by ``importlib.metadata`` looking for distributions:
    what is found there is identified by the imported module or the distribution, not by the folder's names."""
    frame: types.FrameType | None = sys._getframe(2)  # 0: this function, 1: the audit hook, 2: the code that listed
    if frame is None:
        return False
    filename = frame.f_code.co_filename
    return filename.startswith(_IMPORT_LISTERS) or _METADATA_BACKPORT in filename


_ENGINE_DIRS = tuple(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), part) + os.sep
                     for part in ("engine", "identity"))


def _done_by_engine() -> bool:
    """True when the file open or folder listing being audited is the engine's own (the store reading an
    entry or its settings, the key walk listing distributions), whichever library it goes through
    (``np.load``, pyarrow): the first code up the stack that is neither a library nor the standard
    library is then in ``arlo_dag/engine`` or ``arlo_dag/identity``, not in the stage."""
    frame: types.FrameType | None = sys._getframe(2)  # 0: this function, 1: the audit hook, 2: the code that opened or listed
    for _ in range(64):
        if frame is None:
            return False
        filename = frame.f_code.co_filename
        if filename.startswith(_ENGINE_DIRS):
            return True
        if filename != __file__ and not is_library_file(filename):
            return False
        frame = frame.f_back
    return False


_ENVIRON_PLUMBING = frozenset({__file__, os.__file__, getattr(os.getenv, "__code__", None) and os.getenv.__code__.co_filename,
                               Mapping.get.__code__.co_filename})
_FRAMEWORK_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep


def _read_by_user_code() -> bool:
    """True when the code reading ``os.environ`` (past ``os.getenv`` and ``Mapping.get``) is user code: a
    library's or the engine's reads of its own settings are identified with that code (by version)."""
    frame: types.FrameType | None = sys._getframe(2)
    while frame is not None and frame.f_code.co_filename in _ENVIRON_PLUMBING:
        frame = frame.f_back
    if frame is None:
        return True
    filename = frame.f_code.co_filename
    return not (is_library_file(filename) or filename.startswith(_FRAMEWORK_DIR))


class _RecordingEnviron(os._Environ[str]):
    """``os.environ`` while a stage runs: reads are noted (see the module docstring)."""

    def __getitem__(self, key: str) -> str:
        try:
            value = super().__getitem__(key)
        except KeyError:
            _RECORDER.note_env(key, None)
            raise
        _RECORDER.note_env(key, value)
        return value

    def __setitem__(self, key: str, value: str) -> None:
        _RECORDER.note_env_written(key)
        super().__setitem__(key, value)

    def __delitem__(self, key: str) -> None:
        _RECORDER.note_env_written(key)
        super().__delitem__(key)

    def __iter__(self) -> Iterator[str]:
        _RECORDER.note_env_iterated()
        return super().__iter__()


def _recording_environ_class(base: type) -> type:
    """The recording class for ``os.environ`` (whose class is ``os._Environ`` unless a tool replaced it)."""
    if base is os._Environ:
        return _RecordingEnviron
    return type("_RecordingEnviron", (_RecordingEnviron, base), {})


# -- one stage's recording --------------------------------------------------------------------------------------
class Recording:
    """What one stage run reads outside its static key (use as a context manager around the stage).

    Args:
        exclude (tuple[str]): more folders whose files are never inputs (the store's root).
        static_modules (set[str]): modules the static key already covers (left out of the imports).
        static_libraries (set[str]): the ``name==version`` strings the static key already holds.
        all_user_modules (bool, False): also record every user module loaded when the stage ends (for
            a stage whose code looks names up in a way the static walk cannot resolve).
        seed_inputs (list[dict], ()): inputs recorded earlier for the same result (those of a budget
            point the stage continues from), kept in :meth:`inputs`.
    """

    def __init__(self, exclude: Iterable[str] = (), static_modules: Iterable[str] = (),
                 static_libraries: Iterable[str] = (), all_user_modules: bool = False,
                 seed_inputs: Iterable[Input] = ()) -> None:
        self.excluded = _excluded_prefixes(exclude)
        self.static_modules = set(static_modules)
        self.static_libraries = set(static_libraries)
        self.all_user_modules = all_user_modules
        self.seed_inputs = list(seed_inputs)
        self.files: dict[str, Stat | None] = {}  # path -> its stat at its first read, or None when it did not exist
        self.written: set[str] = set()
        self.listings: set[str] = set()
        self.env: dict[str, str | None] = {}
        self.env_written: set[str] = set()
        self.env_iterated = False
        self.imports: set[str] = set()

    def __enter__(self) -> "Recording":
        _RECORDER.start(self)
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        _RECORDER.stop(self)
        return False

    def note_open(self, path: str, writing: bool) -> None:
        """Note a file opened (for writing: it is then the stage's own, never an input)."""
        if writing:
            self.written.add(path)
            return
        if path in self.files or path in self.written or self._excluded(path):
            return
        self.files[path] = stat_of(path)

    def note_listing(self, path: str) -> None:
        """Note a folder listed (unless it is excluded)."""
        if not self._excluded(path + os.sep):
            self.listings.add(path)

    def _excluded(self, path: str) -> bool:
        return (path.startswith(self.excluded) or path.endswith(_SOURCE_SUFFIXES)
                or f"{os.sep}__pycache__{os.sep}" in path or any(m in path for m in _METADATA_DIRS))

    def inputs(self) -> list[Input]:
        """The recorded inputs as JSON-able dicts, sorted (see :func:`describe_input`).

        Raises:
            UnstableInput: a file read by the stage changed while it ran.
        """
        out: dict[str, Input] = {}
        for seed in self.seed_inputs:
            out[_input_id(seed)] = seed
        for path, first in list(self.files.items()):  # a copy: the hook may add to it from another thread
            if path in self.written:
                continue
            now = stat_of(path)
            if now != first:
                raise UnstableInput(f"the file {path} changed while the stage ran")
            item = file_input(path, now)
            if item is not None:
                out[_input_id(item)] = item
        made = {os.path.dirname(p) for p in list(self.written)} | set(self.written)
        for path in list(self.listings):
            if path in made:  # a folder the stage writes into (its own output), not an input
                continue
            item = listing_input(path)
            if item is not None:
                out[_input_id(item)] = item
        env = dict(list(self.env.items()))
        if self.env_iterated:
            env.update({k: v for k, v in os.environ.copy().items() if not k.startswith(_ENGINE_ENV_PREFIX)})
        for name, value in env.items():
            if name not in self.env_written:
                item = {"kind": "env", "name": name, "digest": text_digest(value)}
                out[_input_id(item)] = item
        for item in self._module_inputs():
            out[_input_id(item)] = item
        return [out[k] for k in sorted(out)]

    def inputs_so_far(self) -> list[Input] | None:
        """:meth:`inputs` while the stage still runs (what a budget point offered now depends on), or None
        when a file read has changed since."""
        try:
            return self.inputs()
        except UnstableInput:
            return None

    def _module_inputs(self) -> list[Input]:
        """The user modules imported while the stage ran (and the libraries the static key lacks)."""
        names = set(list(self.imports))
        if self.all_user_modules:
            names.update(n for n, m in list(sys.modules.items()) if m is not None and library_of(n) is None)
        libraries: dict[str, str] = {}
        items: list[Input] = []
        for name in sorted(names):
            top = name.partition(".")[0]
            if name in self.static_modules or name in _MAIN_NAMES or top == _FRAMEWORK:
                continue
            lib = library_of(name) or (library_of(top) if top != name else None)
            if lib is not None:
                if not lib.startswith(_PYTHON_PREFIXES) and lib not in self.static_libraries:
                    libraries.setdefault(top, lib)
                continue
            item = module_input(name)
            if item is not None:
                items.append(item)
        items.extend({"kind": "library", "name": top, "dist": lib} for top, lib in libraries.items())
        return items


def _input_id(item: Mapping[str, Any]) -> str:
    return f"{item['kind']}:{item.get('path') or item.get('name')}"


