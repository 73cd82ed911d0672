"""Where code comes from, and the parts of a code object that decide what it does.

The hasher (:mod:`arlo_dag.identity.hashing`) walks the code a stage reaches.  This module answers the two
questions that walk keeps asking, and memoises both for the life of the process (their answers
cannot change while it runs):

- :func:`library_of` — is a module part of the standard library or of an installed distribution
  (then it is identified by the distribution's name and version, never walked), or is it project or
  user code (a module beside the pipeline file, an editable checkout, ``__main__``, a notebook cell,
  code built by ``exec``), which is walked?
- :func:`code_digest` — the static digest of a code object: bytecode, constants (nested code objects
  by their own digest), names, argument layout, flags and exception table.  File names and line
  numbers are left out, so moving a function within its file keeps its key; a function's docstring
  is left out too.  :func:`code_references` lists the names the code reads (globals and attributes) and the
  modules it imports inside its body.

Nothing here imports a module to classify it: a module that is not imported yet is found with
``importlib.util.find_spec``.
"""

import dis
import hashlib
import importlib.util
import os
import site
import sys
import sysconfig
import types

from arlo_dag.identity.distributions import distribution_names, distribution_version
from arlo_dag.identity.memo_dict import MemoDict

__all__ = ["library_of", "is_library_file", "code_digest", "code_references", "runtime_identity", "MemoDict",
           "PYTHON"]

PYTHON = f"{sys.implementation.name}-{sys.version_info.major}.{sys.version_info.minor}.{sys.version_info.micro}"


def _library_dirs():
    dirs = set()
    for scheme_vars in ({}, {"base": sys.base_prefix, "platbase": sys.base_prefix}):
        paths = sysconfig.get_paths(vars=scheme_vars) if scheme_vars else sysconfig.get_paths()
        for k in ("stdlib", "platstdlib", "purelib", "platlib"):
            if paths.get(k):
                dirs.add(paths[k])
    try:
        dirs.update(site.getsitepackages())
    except AttributeError:  # pragma: no cover - old virtualenv
        pass
    user = getattr(site, "getusersitepackages", lambda: None)()
    if user:
        dirs.add(user)
    return tuple(sorted({os.path.realpath(d) + os.sep for d in dirs}))


def _stdlib_dirs():
    paths = {sysconfig.get_paths(vars={"base": sys.base_prefix, "platbase": sys.base_prefix})[k]
             for k in ("stdlib", "platstdlib")}
    return tuple(sorted({os.path.realpath(p) + os.sep for p in paths}))


_LIB_DIRS = _library_dirs()
_STDLIB_DIRS = _stdlib_dirs()
_SITE_MARKERS = (os.sep + "site-packages" + os.sep, os.sep + "dist-packages" + os.sep)
_KIND = MemoDict()  # module name -> None (user code) or "dist==version"
_LIB_FILES = MemoDict()  # file name -> bool


def _distribution_of(top):
    names = distribution_names(top) or [top]
    return ",".join(f"{name}=={distribution_version(name)}" for name in names)


def _origin(modname):
    mod = sys.modules.get(modname)
    if mod is not None:
        spec = getattr(mod, "__spec__", None)
        origin = getattr(mod, "__file__", None) or getattr(spec, "origin", None)
        return origin, mod
    try:
        spec = importlib.util.find_spec(modname)
    except (ImportError, ValueError, AttributeError):
        return None, None
    return (spec.origin if spec is not None else None), None


def library_of(modname):
    """``'python-3.11.7'``, ``'numpy==2.4.6'``... for library code; None for project or user code.

    Args:
        modname (str, None): a module's ``__name__``.

    A module is library code when it is built in or frozen, or its file lies under the standard
    library or a site-packages directory.  Anything else — no file at all (``__main__`` of
    ``python -c``, ``exec``), or a file elsewhere (the project, an editable install, a script) — is
    user code.
    """
    if not modname:
        return None
    found = _KIND.get(modname, False)
    if found is not False:
        return found
    if modname in sys.builtin_module_names or modname == "builtins":
        kind = PYTHON
    else:
        origin, _ = _origin(modname)
        if origin in ("built-in", "frozen"):
            kind = PYTHON
        elif not origin or not os.path.isabs(origin):
            kind = None
        else:
            real = os.path.realpath(origin)
            in_site = any(m in real for m in _SITE_MARKERS)
            if in_site or real.startswith(_LIB_DIRS):
                kind = PYTHON if (not in_site and real.startswith(_STDLIB_DIRS)) else _distribution_of(
                    modname.partition(".")[0])
            else:
                kind = None
    _KIND[modname] = kind
    return kind


def is_library_file(path):
    """True when ``path`` (a module file or a code object's ``co_filename``) lies in a library directory."""
    found = _LIB_FILES.get(path)
    if found is None:
        if not path or not os.path.isabs(path):
            found = False
        else:
            real = os.path.realpath(path)
            found = any(m in real for m in _SITE_MARKERS) or real.startswith(_LIB_DIRS)
        _LIB_FILES[path] = found
    return found


def runtime_identity():
    """The interpreter every key depends on (its bytecode and standard library)."""
    return PYTHON


# -- code objects --------------------------------------------------------------------------------------------
_CODE_DIGESTS = MemoDict()  # (id(code), skip_doc) -> (code, digest, references); the code object is kept so its id is not reused
_IMPORT_OPS = {"IMPORT_NAME"}
_IMPORT_NAME = dis.opmap["IMPORT_NAME"]


def _const_form(const):
    if isinstance(const, types.CodeType):
        return ("code", code_digest(const))
    if isinstance(const, (tuple, list)):
        return (type(const).__name__, tuple(_const_form(c) for c in const))
    if isinstance(const, frozenset):
        return ("frozenset", tuple(sorted(repr(_const_form(c)) for c in const)))
    return (type(const).__name__, repr(const))


def _analyse(code, skip_doc=False):
    entry = _CODE_DIGESTS.get((id(code), skip_doc))
    if entry is not None and entry[0] is code:
        return entry
    consts = list(code.co_consts)
    if skip_doc and consts and isinstance(consts[0], str):
        consts[0] = "<docstring>"
    names = set(code.co_names)
    imports = []
    last_consts = []
    # the instructions are read only for the imports: code without an IMPORT_NAME opcode (at the even
    # offsets of its word code) has none, and is not disassembled
    for ins in (dis.get_instructions(code) if _IMPORT_NAME in code.co_code[::2] else ()):
        if ins.opname == "LOAD_CONST":
            last_consts = (last_consts + [ins.argval])[-2:]
        elif ins.opname in _IMPORT_OPS:
            level = last_consts[0] if len(last_consts) == 2 and isinstance(last_consts[0], int) else 0
            imports.append((ins.argval, level))
            last_consts = []
        else:
            last_consts = []
    for const in consts:
        if isinstance(const, types.CodeType):
            _, _, (sub_names, sub_imports) = _analyse(const)
            names |= sub_names
            imports.extend(sub_imports)
    parts = (code.co_code, tuple(_const_form(c) for c in consts), code.co_names, code.co_varnames,
             code.co_freevars, code.co_cellvars, code.co_argcount, code.co_posonlyargcount, code.co_kwonlyargcount,
             code.co_flags, code.co_name, getattr(code, "co_exceptiontable", b""))
    digest = hashlib.sha256(repr(parts).encode()).hexdigest()
    entry = (code, digest, (frozenset(names), tuple(sorted(set(imports)))))
    _CODE_DIGESTS[(id(code), skip_doc)] = entry
    return entry


def code_digest(code, skip_doc=False):
    """The sha256 of what a code object does (see the module docstring).

    Args:
        code (types.CodeType): the code object.
        skip_doc (bool, False): its first constant is the function's docstring: leave it out.
    """
    return _analyse(code, skip_doc)[1]


def code_references(code):
    """``(names, imports)`` of a code object and the code nested in it.

    ``names`` is every global or attribute name it reads; ``imports`` the ``(module, level)`` pairs
    of the ``import`` statements in its body (``level`` > 0 for relative imports).
    """
    return _analyse(code)[2]
