"""The package's structure, read from its source (docs/architecture.md): no import cycle.

Static checks on the AST: nothing here imports the package's modules.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "rattlejax"
ARCHITECTURE = ROOT / "docs" / "architecture.md"


def _modules(package: pathlib.Path = PACKAGE) -> dict[str, pathlib.Path]:
    """Dotted name -> file of every module of the package (a package by its `__init__`)."""
    out = {}
    for p in sorted(package.rglob("*.py")):
        parts = p.relative_to(package.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _is_package(name: str, modules: dict[str, pathlib.Path]) -> bool:
    return modules[name].name == "__init__.py"


def _import_targets(node: ast.AST, here: str, modules: dict[str, pathlib.Path]) -> set[str]:
    """The package's modules an import statement loads (`from . import x` loads `x` if it is a
    module, else the package it is read from)."""
    out: set[str] = set()
    if isinstance(node, ast.Import):
        for a in node.names:
            parts = a.name.split(".")
            for i in range(len(parts), 0, -1):  # `import a.b.c` loads a.b.c (and the packages above)
                name = ".".join(parts[:i])
                if name in modules:
                    out.add(name)
                    break
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            base = here.split(".") if _is_package(here, modules) else here.split(".")[:-1]
            base = base[: len(base) - (node.level - 1)]
            base_name = ".".join(base + ([node.module] if node.module else []))
        else:
            base_name = node.module or ""
        for a in node.names:
            sub = f"{base_name}.{a.name}"
            if sub in modules:
                out.add(sub)
            elif base_name in modules:
                out.add(base_name)
    out.discard(here)
    return out


def import_graph(modules: dict[str, pathlib.Path] | None = None) -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere: at module level, inside functions
    (deferred imports) and under `if TYPE_CHECKING:` alike."""
    modules = _modules() if modules is None else modules
    graph = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        graph[name] = set().union(*(_import_targets(n, name, modules) for n in ast.walk(tree)))
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one module (or a self-loop)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_tarjan_finds_a_cycle():
    """The cycle finder itself: a deferred import that closes a loop is found."""
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert strongly_connected(g) == [["a", "b", "c"]]
    assert strongly_connected({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    """No module of the package imports, directly or through others, a module that imports it,
    counting imports inside functions (a deferred import only hides a cycle) and the
    package's typing-only imports (so no module may import the package `__init__` itself)."""
    graph = import_graph()
    assert "rattlejax._dynamics" in graph and graph["rattlejax._simulate"]  # the scan sees the package
    cycles = strongly_connected(graph)
    assert cycles == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


@pytest.mark.parametrize("module", ["rattlejax._checks"])
def test_generic_checks_import_nothing_from_the_package(module):
    """The generic checks are the bottom of the stack: every model module imports them."""
    graph = import_graph()
    assert graph[module] == set()
