"""The package's layers point one way.

The imports of every module of the installed packages are read with ``ast`` (function-local ones
included): ``arlo_dag`` never imports ``stages`` or ``pipelines``; inside ``arlo_dag`` a module
imports only its own layer or the layers below it, and no module imports itself back through a
cycle at run time (imports under ``if TYPE_CHECKING:``, for annotations only, are no edge of a cycle).  (Function size is left to ruff's McCabe rule, ``C901`` in ``pyproject.toml``.)
"""

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "arlo_dag"

# Bottom to top.  A module may import from its own layer or from one listed before it.
LAYERS = ["core", "identity", "units", "engine", "blocks", "tuners", "app"]
TOP_LEVEL = {"__init__", "__main__"}  # the public face: may import every layer


def _module_name(path):
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _type_checking_only(tree):
    """The ids of the import nodes under ``if TYPE_CHECKING:`` (never run)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", None)) == "TYPE_CHECKING":
            out.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return out


def _imports(path, runtime_only=False):
    """Every module ``path`` imports (absolute names), with the line of each import (``runtime_only``: not
    those under ``if TYPE_CHECKING:``)."""
    tree = ast.parse(path.read_text())
    skip = _type_checking_only(tree) if runtime_only else set()
    mod = _module_name(path)
    package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.extend((a.name, node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.append((name, node.lineno))
            # `from pkg import submodule` imports the submodule too
            out.extend((f"{name}.{a.name}", node.lineno) for a in node.names)
    return out


def _modules():
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _existing(name, known):
    """The longest prefix of ``name`` that is one of our modules (None: not ours)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        cand = ".".join(parts[:i])
        if cand in known:
            return cand
    return None


def _layer(module):
    parts = module.split(".")
    if len(parts) == 1:
        return None
    return parts[1] if parts[1] in LAYERS else parts[1]


@pytest.mark.slow
def test_arlo_dag_imports_neither_stages_nor_pipelines():
    bad = [f"{_module_name(p)}:{line} imports {name}" for p in _modules() for name, line in _imports(p)
           if name.split(".")[0] in ("stages", "pipelines")]
    assert not bad, bad


def test_every_module_sits_in_a_layer():
    stray = [_module_name(p) for p in _modules()
             if p.parent == PACKAGE and p.stem not in TOP_LEVEL]
    assert not stray, f"modules outside the layer subpackages: {stray}"
    unknown = {p.relative_to(PACKAGE).parts[0] for p in _modules() if p.parent != PACKAGE} - set(LAYERS)
    assert not unknown, f"subpackages that are not a declared layer: {unknown}"


@pytest.mark.slow
def test_imports_point_only_downward():
    known = {_module_name(p) for p in _modules()}
    bad = []
    for path in _modules():
        mod = _module_name(path)
        if path.parent == PACKAGE:
            continue
        own = LAYERS.index(_layer(mod))
        for name, line in _imports(path):
            target = _existing(name, known)
            if target is None or target == "arlo_dag":
                if target == "arlo_dag" and name == "arlo_dag":
                    bad.append(f"{mod}:{line} imports the package face 'arlo_dag'")
                continue
            layer = _layer(target)
            if layer is not None and LAYERS.index(layer) > own:
                bad.append(f"{mod}:{line} ({LAYERS[own]}) imports {target} ({layer})")
    assert not bad, "\n".join(bad)


@pytest.mark.slow
def test_no_import_cycle_inside_arlo_dag():
    known = {_module_name(p) for p in _modules()}
    graph = {}
    for path in _modules():
        mod = _module_name(path)
        if path.parent == PACKAGE:
            continue
        deps = {_existing(name, known) for name, _ in _imports(path, runtime_only=True)}
        # a package's __init__ is imported on the way to its submodules: not an edge of the cycle check
        graph[mod] = {d for d in deps if d and d != mod and d != "arlo_dag" and not mod.startswith(d + ".")}
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == "open":
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)
