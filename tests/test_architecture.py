"""The package's structure, read from its source (docs/architecture.md): no import cycle, no
module that assigns another module's attributes, every module named in the architecture page.

Static checks on the AST: nothing here imports the package's modules.
"""

from __future__ import annotations

import ast
import importlib.machinery
import importlib.util
import pathlib
import re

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


# ----------------------------------------------------------------------------- attributes

#: Module attributes the standard library documents as meant to be replaced by a program.
DOCUMENTED_HOOKS = {("warnings", "showwarning")}
#: `rattlejax.cli.lean_xarray`: xarray's dask probes, replaced in the command line's own
#: process only, because it measurably pays (a warm `rattlejax sweep --n-freq 16`: 1.88 s
#: against 2.21 s without it, median of 3 on 2 cores; dask.array is never imported) and is
#: tested (tests/test_cli.py::test_lean_xarray_keeps_dask_out_and_dask_arrays_working). Any
#: other foreign attribute assigned anywhere in the package fails the test below.
MEASURED_PATCHES = {
    ("xarray.namedarray.utils", "is_dask_collection"),
    ("xarray.backends.locks", "get_dask_scheduler"),
    ("xarray.backends.writers", "get_dask_scheduler"),
}


def _module_file(dotted: str) -> bool:
    """Whether `dotted` names a module (of any installed package), found without importing it."""
    parts = dotted.split(".")
    if parts[0] == "rattlejax":
        spec = importlib.machinery.PathFinder.find_spec(parts[0], [str(ROOT)])
    else:
        spec = importlib.util.find_spec(parts[0])  # a top-level name: nothing is imported
    if spec is None:
        return False
    if len(parts) == 1:
        return True
    for loc in spec.submodule_search_locations or []:
        p = pathlib.Path(loc, *parts[1:])
        if p.with_suffix(".py").is_file() or (p / "__init__.py").is_file() or p.is_dir():
            return True
    return False


def _module_names(tree: ast.AST, here: str, modules: dict[str, pathlib.Path]) -> dict[str, str]:
    """Names bound to modules by the file's import statements (any scope) -> module."""
    out = {}
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            for a in n.names:
                if a.asname:
                    out[a.asname] = a.name
                else:
                    out[a.name.split(".")[0]] = a.name.split(".")[0]
        elif isinstance(n, ast.ImportFrom):
            if n.level:
                base = here.split(".") if _is_package(here, modules) else here.split(".")[:-1]
                base = base[: len(base) - (n.level - 1)]
                base_name = ".".join(base + ([n.module] if n.module else []))
            else:
                base_name = n.module or ""
            for a in n.names:
                full = f"{base_name}.{a.name}"
                if full in modules or (not n.level and _module_file(full)):
                    out[a.asname or a.name] = full
    return out


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        head = _dotted(node.value)
        return None if head is None else f"{head}.{node.attr}"
    return None


def _as_module(expr: ast.AST, names: dict[str, str]) -> str | None:
    """The module `expr` (a name or a dotted attribute of one) stands for, if it is one."""
    dotted = _dotted(expr)
    if dotted is None:
        return None
    head, _, rest = dotted.partition(".")
    if head not in names:
        return None
    full = names[head] + (f".{rest}" if rest else "")
    return full if not rest or _module_file(full) else None


def foreign_assignments(
    path: pathlib.Path, here: str, modules: dict[str, pathlib.Path], allowed=DOCUMENTED_HOOKS | MEASURED_PATCHES
) -> list[str]:
    """`mod.attr = ...`, `mod.attr += ...`, `del mod.attr` and `setattr(mod, ...)` /
    `delattr(mod, ...)` where `mod` is an imported module, as `line: text`; the loop variable
    of `for m in (mod1, mod2):` counts as each of them."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = _module_names(tree, here, modules)
    loops: dict[str, list[ast.AST]] = {}
    for n in ast.walk(tree):
        if isinstance(n, ast.For) and isinstance(n.target, ast.Name) and isinstance(n.iter, (ast.Tuple, ast.List)):
            loops.setdefault(n.target.id, []).extend(n.iter.elts)

    def modules_of(expr: ast.AST) -> list[str]:
        if isinstance(expr, ast.Name) and expr.id in loops and expr.id not in names:
            return [m for e in loops[expr.id] if (m := _as_module(e, names))]
        m = _as_module(expr, names)
        return [m] if m else []

    found = []
    for n in ast.walk(tree):
        targets: list[ast.AST] = []
        if isinstance(n, ast.Assign):
            targets = list(n.targets)
        elif isinstance(n, (ast.AugAssign, ast.AnnAssign)):
            targets = [n.target]
        elif isinstance(n, ast.Delete):
            targets = list(n.targets)
        flat = []
        for t in targets:
            flat.extend(t.elts if isinstance(t, (ast.Tuple, ast.List)) else [t])
        hits = [(m, t.attr) for t in flat if isinstance(t, ast.Attribute) for m in modules_of(t.value)]
        if (
            isinstance(n, ast.Call)
            and isinstance(n.func, ast.Name)
            and n.func.id in ("setattr", "delattr")
            and n.args
            and (ms := modules_of(n.args[0]))
        ):
            attr = n.args[1].value if len(n.args) > 1 and isinstance(n.args[1], ast.Constant) else "?"
            hits += [(m, attr) for m in ms]
        for m, attr in hits:
            if m != here and (m, attr) not in allowed:
                where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
                found.append(f"{where}:{n.lineno}: {m}.{attr}")
    return found


def test_attribute_scan_sees_assignments(tmp_path):
    """The scan itself: each form of assigning another module's attribute is found."""
    pkg = tmp_path / "rattlejax"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "_a.py").write_text("x = 1\n")
    src = (
        "import os\nimport os.path as osp\nfrom . import _a\n"
        "def f():\n    from xarray.backends import locks\n    for m in (locks, _a):\n        setattr(m, 'y', 1)\n"
        "_a.x = 2\nos.sep += '/'\nosp.sep = 1\ndel _a.x\nsetattr(_a, 'x', 3)\n"
        "import warnings\nwarnings.showwarning = print\nglobal_ = 1\nobj = object()\nobj.attr = 1\n"
    )
    (pkg / "_b.py").write_text(src)
    mods = _modules(pkg)
    found = [s.split(": ", 1)[1] for s in foreign_assignments(pkg / "_b.py", "rattlejax._b", mods)]
    if _module_file("xarray.backends.locks"):
        assert "xarray.backends.locks.y" in found
    expected = ["rattlejax._a.y", "rattlejax._a.x", "os.sep", "os.path.sep", "rattlejax._a.x", "rattlejax._a.x"]
    assert sorted(f for f in found if f.startswith(("rattlejax", "os"))) == sorted(expected)


def test_no_module_assigns_another_modules_attribute():
    """Nothing in the package replaces another module's attribute at run time (a module's own
    globals, changed through `global` or a function of that module, are fine)."""
    modules = _modules()
    found = [f for name, path in modules.items() for f in foreign_assignments(path, name, modules)]
    assert found == []
    # the exemptions name what the command line really does (drop them with `lean_xarray`)
    strict = foreign_assignments(PACKAGE / "cli" / "__init__.py", "rattlejax.cli", modules, allowed=DOCUMENTED_HOOKS)
    assert {tuple(f.split(": ", 1)[1].rsplit(".", 1)) for f in strict} == MEASURED_PATCHES


# ----------------------------------------------------------------------------- documentation


def test_every_module_is_named_in_the_architecture_page():
    """docs/architecture.md has a row for every module of the package (by its path inside the
    package, e.g. `_dynamics`, `_batch/runner`, `cli/_sweep`)."""
    text = ARCHITECTURE.read_text()
    named = set(re.findall(r"`([\w/.]+)`", text))
    missing = []
    for p in sorted(PACKAGE.rglob("*.py")):
        rel = p.relative_to(PACKAGE).with_suffix("").as_posix()
        if rel == "__init__":
            continue
        if rel.endswith("/__init__"):
            rel = rel[: -len("/__init__")] + "/"
        if rel not in named and rel.rstrip("/") not in named:
            missing.append(rel)
    assert missing == [], f"modules missing from {ARCHITECTURE.name}: {missing}"


@pytest.mark.parametrize("module", ["rattlejax._checks"])
def test_generic_checks_import_nothing_from_the_package(module):
    """The generic checks are the bottom of the stack: every model module imports them."""
    graph = import_graph()
    assert graph[module] == set()


def _table_order() -> dict[str, int]:
    """Module -> its row in the architecture page's table of modules."""
    rows = re.findall(r"^\| `([\w/]+)` \|", ARCHITECTURE.read_text(), re.MULTILINE)
    return {
        ("rattlejax" if r == "__init__" else "rattlejax." + r.rstrip("/").replace("/", ".")): i
        for i, r in enumerate(rows)
    }


def test_modules_import_only_modules_above_them_in_the_table():
    """The page's table is a layering: each module imports (anywhere, deferred imports too)
    only modules listed above it; the package `__init__` aside, whose typing-only imports
    name every public module."""
    order = _table_order()
    graph = import_graph()
    upward = [
        f"{a} imports {b}"
        for a, targets in sorted(graph.items())
        if a != "rattlejax" and a in order
        for b in sorted(targets)
        if b in order and order[b] > order[a]
    ]
    assert upward == []
