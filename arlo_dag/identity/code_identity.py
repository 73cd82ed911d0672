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
from typing import Any

from arlo_dag.core.session import current_session
from arlo_dag.identity.distributions import distribution_files_digest, distribution_names, distribution_version
from arlo_dag.identity.memo_dict import MemoDict

__all__ = ["library_of", "is_library_file", "code_digest", "code_references", "runtime_identity", "MemoDict",
           "dynamic_lookups", "DynamicLookup", "PYTHON"]

PYTHON = f"{sys.implementation.name}-{sys.version_info.major}.{sys.version_info.minor}.{sys.version_info.micro}"


def _library_dirs() -> tuple[str, ...]:
    """The standard library's and the site-packages folders (real paths, each ending with a separator)."""
    dirs: set[str] = set()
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


def _stdlib_dirs() -> tuple[str, ...]:
    """The standard library's folders (real paths, each ending with a separator)."""
    paths = {sysconfig.get_paths(vars={"base": sys.base_prefix, "platbase": sys.base_prefix})[k]
             for k in ("stdlib", "platstdlib")}
    return tuple(sorted({os.path.realpath(p) + os.sep for p in paths}))


_LIB_DIRS = _library_dirs()
_STDLIB_DIRS = _stdlib_dirs()
_SITE_MARKERS = (os.sep + "site-packages" + os.sep, os.sep + "dist-packages" + os.sep)
_KIND = current_session().memo("identity.code_identity.kind")  # module name -> None (user code) or "dist==version"
_LIB_FILES = current_session().memo("identity.code_identity.lib_files")  # file name -> bool


def _distribution_of(top: str) -> str:
    """``name==version`` of each distribution providing ``top``, with a digest of its installed files
    (``name==version#digest``) so that a reinstall with other code under the same version is seen."""
    names = distribution_names(top) or [top]
    out = []
    for name in names:
        files = distribution_files_digest(name)
        out.append(f"{name}=={distribution_version(name)}" + (f"#{files}" if files else ""))
    return ",".join(out)


def _origin(modname: str) -> tuple[str | None, types.ModuleType | None]:
    """Where a module's code lies (its file, ``'built-in'``, ``'frozen'`` or None) and the module if it is loaded."""
    mod = sys.modules.get(modname)
    if mod is not None:
        spec = getattr(mod, "__spec__", None)
        origin = getattr(mod, "__file__", None) or getattr(spec, "origin", None)
        return origin, mod
    top, dot, _ = modname.partition(".")
    if dot and top not in sys.modules:
        # find_spec of a submodule imports its parent packages, and a library's package import can be heavy
        # (MushroomRL's loads torch): a library package's own file says where its submodules lie
        try:
            spec = importlib.util.find_spec(top)
        except (ImportError, ValueError, AttributeError):
            spec = None
        origin = getattr(spec, "origin", None)
        if origin and origin not in ("built-in", "frozen") and is_library_file(origin):
            return origin, None
    try:
        spec = importlib.util.find_spec(modname)
    except (ImportError, ValueError, AttributeError):
        return None, None
    return (spec.origin if spec is not None else None), None


def library_of(modname: str | None) -> str | None:
    """``'python-3.11.7'``, ``'numpy==2.4.6'``... for library code; None for project or user code.

    Args:
        modname (str, None): a module's ``__name__``; None or ``''`` is user code.

    A module is library code when it is built in or frozen, or its file lies under the standard
    library or a site-packages directory.  Anything else — no file at all (``__main__`` of
    ``python -c``, ``exec``), or a file elsewhere (the project, an editable install, a script) — is
    user code.
    """
    if not modname:
        return None
    found = _KIND.get(modname, False)
    if found is not False:
        remembered: str | None = found
        return remembered
    if modname in sys.builtin_module_names or modname == "builtins":
        kind = PYTHON
    else:
        origin, _ = _origin(modname)
        if origin in ("built-in", "frozen"):
            kind = PYTHON
        elif not origin or not os.path.isabs(origin) or not is_library_file(origin):
            kind = None
        else:
            real = os.path.realpath(origin)
            in_stdlib = not any(m in real for m in _SITE_MARKERS) and real.startswith(_STDLIB_DIRS)
            kind = PYTHON if in_stdlib else _distribution_of(modname.partition(".")[0])
    _KIND[modname] = kind
    return kind


def is_library_file(path: str | None) -> bool:
    """True when ``path`` (a module file or a code object's ``co_filename``) lies in a library directory.

    Args:
        path (str, None): the file name; one that is not absolute (``<string>``) is not a library's,
            except the ``<frozen ...>`` names of modules frozen into the interpreter.
    """
    found: bool | None = _LIB_FILES.get(path)
    if found is None:
        if path and path.startswith("<frozen "):  # a module frozen into the interpreter (_collections_abc...)
            found = True
        elif not path or not os.path.isabs(path):
            found = False
        else:
            real = os.path.realpath(path)
            found = any(m in real for m in _SITE_MARKERS) or real.startswith(_LIB_DIRS)
        _LIB_FILES[path] = found
    return found


def runtime_identity() -> str:
    """The interpreter every key depends on (its bytecode and standard library)."""
    return PYTHON


# -- code objects --------------------------------------------------------------------------------------------
_CODE_DIGESTS = current_session().memo("identity.code_identity.code_digests")  # (id(code), skip_doc) -> (code, digest, references); the code object is kept so its id is not reused
_IMPORT_OPS = {"IMPORT_NAME"}
#: ``(names, imports)`` of a code object: see :func:`code_references`.
References = tuple[frozenset[str], tuple[tuple[str, int], ...]]
#: What :func:`_analyse` remembers of a code object: the object itself, its digest and its references.
_Analysis = tuple[types.CodeType, str, References]
_IMPORT_NAME = dis.opmap["IMPORT_NAME"]


def _const_form(const: object) -> tuple[str, object]:
    if isinstance(const, types.CodeType):
        return ("code", code_digest(const))
    if isinstance(const, (tuple, list)):
        return (type(const).__name__, tuple(_const_form(c) for c in const))
    if isinstance(const, frozenset):
        return ("frozenset", tuple(sorted(repr(_const_form(c)) for c in const)))
    return (type(const).__name__, repr(const))


def _analyse(code: types.CodeType, skip_doc: bool = False) -> _Analysis:
    entry: _Analysis | None = _CODE_DIGESTS.get((id(code), skip_doc))
    if entry is not None and entry[0] is code:
        return entry
    consts = list(code.co_consts)
    if skip_doc and consts and isinstance(consts[0], str):
        consts[0] = "<docstring>"
    names = set(code.co_names)
    imports: list[tuple[str, int]] = []
    last_consts: list[object] = []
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


def code_digest(code: types.CodeType, skip_doc: bool = False) -> str:
    """The sha256 of what a code object does (see the module docstring).

    Args:
        code (types.CodeType): the code object.
        skip_doc (bool, False): its first constant is the function's docstring: leave it out.
    """
    return _analyse(code, skip_doc)[1]


def code_references(code: types.CodeType) -> References:
    """``(names, imports)`` of a code object and the code nested in it.

    ``names`` is every global or attribute name it reads; ``imports`` the ``(module, level)`` pairs
    of the ``import`` statements in its body (``level`` > 0 for relative imports).
    """
    return _analyse(code)[2]


# -- names looked up by a computed name ------------------------------------------------------------------------
_DYNAMIC_CALLS = frozenset({"getattr", "setattr", "hasattr", "delattr", "globals", "vars", "eval", "exec",
                            "__import__", "import_module"})
_ATTR_CALLS = frozenset({"getattr", "setattr", "hasattr", "delattr"})
_LOADS = frozenset({"LOAD_GLOBAL", "LOAD_NAME"})
_CALL_OPS = frozenset({"PRECALL", "CALL", "CALL_FUNCTION", "CALL_FUNCTION_EX", "CALL_METHOD", "KW_NAMES"})
_DYNAMIC = current_session().memo("identity.code_identity.dynamic")  # id(code) -> (code, lookups)
_MAX_CALL_SCAN = 200


class DynamicLookup(tuple[str, "tuple[str, ...] | None", Any, "int | None"]):
    """One call that looks a name or module up at run time: ``(kind, target, name, line)``.

    ``kind`` is the builtin called (``'getattr'``, ``'globals'``, ``'import_module'``, ``'eval'``...);
    ``target`` the dotted global it is called on (``('helpers',)``, ``('pkg', 'sub')``) or None when
    that is a local value or an expression; ``name`` the literal name (or module, or source string)
    when the code spells it out, a ``('global', NAME)`` pair when it is a module-level constant, and
    None when it is computed; ``line`` the source line.
    """

    __slots__ = ()

    @property
    def kind(self) -> str:
        """The builtin called."""
        return self[0]

    @property
    def target(self) -> tuple[str, ...] | None:
        """The dotted global it is called on, or None."""
        return self[1]

    @property
    def name(self) -> Any:
        """The literal name (a str), a ``('global', NAME)`` pair, or None."""
        return self[2]

    @property
    def line(self) -> int | None:
        """The source line."""
        return self[3]


def _stack_effect(ins: dis.Instruction) -> int | None:
    try:
        return dis.stack_effect(ins.opcode, ins.arg if ins.opcode >= dis.HAVE_ARGUMENT else None, jump=False)
    except ValueError:
        return None


def _call_arguments(instrs: list[dis.Instruction], after: int) -> tuple[list[list[dis.Instruction]], int] | None:
    """The instructions of each positional argument of the call whose callable was loaded just before
    ``instrs[after]``, and the index of the instruction after the call; None when the shape is not a
    plain call (a jump inside, starred arguments, too long).

    The call is the first ``PRECALL``/``CALL`` met at a stack depth equal to its argument count (a
    call nested in an argument sits deeper); argument ``j`` ends at the last instruction after which
    the depth is ``j + 1`` and never falls below it again before the call."""
    depths: list[int] = []
    body: list[dis.Instruction] = []
    depth = 0
    for k in range(after, min(len(instrs), after + _MAX_CALL_SCAN)):
        ins = instrs[k]
        if ins.opname in ("PRECALL", "CALL") and depth == ins.arg:
            end = k + 1
            while end < len(instrs) and instrs[end].opname in _CALL_OPS:
                end += 1
            args = _split_arguments(body, depths, ins.arg)
            return None if args is None else (args, end)
        if "JUMP" in ins.opname or ins.opname in ("FOR_ITER", "SEND", "CALL_FUNCTION_EX"):
            return None
        effect = 0 if ins.opname == "KW_NAMES" else _stack_effect(ins)
        if effect is None:
            return None
        depth += effect
        if depth < 0:
            return None
        body.append(ins)
        depths.append(depth)
    return None


def _split_arguments(body: list[dis.Instruction], depths: list[int], n: int) -> list[list[dis.Instruction]] | None:
    args, start = [], 0
    for j in range(n):
        end = None
        for k in range(start, len(body)):
            if depths[k] == j + 1 and all(d >= j + 1 for d in depths[k:]):
                end = k
        if end is None:
            return None
        args.append(body[start:end + 1])
        start = end + 1
    return args


def _target_of(arg: list[dis.Instruction]) -> tuple[str, ...] | None:
    """``('mod', 'attr', ...)`` when an argument is a global followed by attribute loads, else None."""
    if not arg or arg[0].opname not in _LOADS or any(i.opname not in ("LOAD_ATTR", "LOAD_METHOD") for i in arg[1:]):
        return None
    return tuple(i.argval for i in arg)


def _name_of_arg(arg: list[dis.Instruction]) -> str | tuple[str, str] | None:
    if len(arg) == 1 and arg[0].opname == "LOAD_CONST" and isinstance(arg[0].argval, str):
        return arg[0].argval
    if len(arg) == 1 and arg[0].opname in _LOADS:
        return ("global", arg[0].argval)
    return None


def _subscript_name(instrs: list[dis.Instruction], end: int) -> str | None:
    """The literal key of ``<call>()[KEY]`` or ``<call>().get(KEY...)`` right after a call, else None."""
    if end + 1 >= len(instrs):
        return None
    first, second = instrs[end], instrs[end + 1]
    if first.opname == "LOAD_CONST" and isinstance(first.argval, str) and second.opname == "BINARY_SUBSCR":
        return first.argval
    if first.opname in ("LOAD_METHOD", "LOAD_ATTR") and first.argval == "get" and second.opname == "LOAD_CONST" \
            and isinstance(second.argval, str):
        return second.argval
    return None


def _scan_dynamic(code: types.CodeType) -> list[DynamicLookup]:
    """The :class:`DynamicLookup` calls of one code object (not of the code nested in it)."""
    out = []
    instrs = list(dis.get_instructions(code))
    for i, ins in enumerate(instrs):
        kind = None
        if ins.opname in _LOADS and ins.argval in _DYNAMIC_CALLS and ins.argval != "import_module":
            kind = ins.argval
        elif ins.opname in ("LOAD_ATTR", "LOAD_METHOD") and ins.argval == "import_module":
            kind = "import_module"
        if kind is None:
            continue
        line = ins.positions.lineno if ins.positions is not None else None
        parsed = _call_arguments(instrs, i + 1)
        if parsed is None:
            out.append(DynamicLookup((kind, None, None, line)))
            continue
        args, end = parsed
        if kind in _ATTR_CALLS:
            target = _target_of(args[0]) if args else None
            name = _name_of_arg(args[1]) if len(args) > 1 else None
            out.append(DynamicLookup((kind, target, name if isinstance(name, str) else None, line)))
        elif kind == "vars":
            target = _target_of(args[0]) if args else None
            out.append(DynamicLookup((kind, target, _subscript_name(instrs, end), line)))
        elif kind == "globals":
            out.append(DynamicLookup((kind, None, _subscript_name(instrs, end), line)))
        else:  # import_module, __import__, eval, exec: the first argument says what
            out.append(DynamicLookup((kind, None, _name_of_arg(args[0]) if args else None, line)))
    return out


def dynamic_lookups(code: types.CodeType) -> tuple[DynamicLookup, ...]:
    """The :class:`DynamicLookup` calls of a code object and the code nested in it (memoised)."""
    entry = _DYNAMIC.get(id(code))
    if entry is not None and entry[0] is code:
        lookups: tuple[DynamicLookup, ...] = entry[1]
        return lookups
    names = set(code.co_names)
    found: list[DynamicLookup] = []
    if names & _DYNAMIC_CALLS:
        found.extend(_scan_dynamic(code))
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            found.extend(dynamic_lookups(const))
    _DYNAMIC[id(code)] = (code, tuple(found))
    return tuple(found)
