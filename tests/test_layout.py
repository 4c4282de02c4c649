"""The package's layout is its architecture: no import cycles, a small top level, no private
names taken from another module. Read from the source (ast), nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "mjnav"
# the package's faces and its core modules (issue M9); everything else lives in a sub-package
TOP_LEVEL = {
    "__init__",
    "__main__",
    "cli",
    "config",
    "types",
    "errors",
    "world",
    "loop",
    "build",
    "record",
    "metrics",
    "measurement",
    "disturbance",
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _runtime_imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import, at module level or inside functions, except under ``if TYPE_CHECKING``."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def _package(name: str) -> str:
    return name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]


def _targets(name: str, node: ast.Import | ast.ImportFrom) -> set[str]:
    """The mjnav modules an import runs: the module itself and the packages above it."""
    if isinstance(node, ast.Import):
        bases = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:  # relative import
            pkg = _package(name).split(".")
            base = ".".join(pkg[: len(pkg) - node.level + 1] + ([base] if base else []))
        bases = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
    # importing mjnav.a.b runs the package mjnav.a first, unless the importer is inside it
    # (then that package is already being imported: its own submodules import each other)
    own = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 2)}
    own.add(_package(name))
    out = set()
    for b in bases:
        while b.startswith("mjnav.") and b not in MODULES:
            b = b.rpartition(".")[0]
        parts = b.split(".")
        for i in range(2, len(parts) + 1):
            mod = ".".join(parts[:i])
            if mod in MODULES and (mod == b or mod not in own):
                out.add(mod)
    out.discard(name)
    return out


def import_graph() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        graph[name] = set().union(*(_targets(name, n) for n in _runtime_imports(tree)))
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_the_cycle_finder_finds_a_planted_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_in_mjnav():
    graph = import_graph()
    assert len(graph) > 50  # it read the package
    assert "mjnav.config.load" in graph["mjnav.config"]
    assert "mjnav.world" in graph["mjnav.config.load"]
    assert cycles(graph) == []


def test_the_top_level_holds_only_the_faces_and_the_core():
    top = {p.stem for p in ROOT.glob("*.py")} | {
        p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()
    }
    packages = top - TOP_LEVEL
    assert {p for p in packages if not (ROOT / p).is_dir()} == set()  # loose modules
    assert {p.stem for p in ROOT.glob("*.py")} <= TOP_LEVEL


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_private_name_is_imported_from_another_module(name):
    tree = ast.parse(MODULES[name].read_text())
    private = [
        f"{node.module}.{a.name}"
        for node in _runtime_imports(tree)
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mjnav")
        for a in node.names
        if a.name.startswith("_") and not a.name.startswith("__")  # __version__ is public
    ]
    assert private == []


def test_only_mjnav_sim_imports_mujoco_itself():
    """MUJOCO_GL is read once, at ``import mujoco``: everything else takes MuJoCo from
    `mjnav.sim`, which sets it first."""
    direct = sorted(
        name
        for name, path in MODULES.items()
        if not name.startswith("mjnav.sim")
        for node in _runtime_imports(ast.parse(path.read_text()))
        if (isinstance(node, ast.Import) and any(a.name == "mujoco" for a in node.names))
        or (isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "mujoco")
    )
    assert direct == []
