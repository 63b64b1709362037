"""The package's import graph: no cycles, and the library packages stay libraries.

Walks every module's ``import`` statements (module level and inside functions; imports
under ``if TYPE_CHECKING:`` do not run and are skipped) and checks:

* no import cycle between the modules of ``pps_bt``;
* the library packages (robot, kernels, knowledge, pps, control, planning, perception)
  import neither
  the simulator (``pps_bt.sim``), the experiments, the CLI nor matplotlib;
* ``pps_bt.kernels`` is a leaf: it imports nothing of pps_bt but itself.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "pps_bt"
LIBRARIES = ("robot", "kernels", "knowledge", "pps", "control", "planning", "perception",
             "grasping", "skills", "behaviors", "dialogue", "bags")
FORBIDDEN = ("pps_bt.sim", "pps_bt.experiments", "pps_bt.cli", "pps_bt.demo", "matplotlib")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(path: Path) -> set[str]:
    """Absolute names of the modules ``path`` imports at run time."""
    tree = ast.parse(path.read_text(), filename=str(path))
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for inner in node.body:
                skipped.update(id(n) for n in ast.walk(inner))
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{alias.name}" for alias in node.names)
    return out


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in ROOT.rglob("*.py")}
    edges: dict[str, set[str]] = {}
    for name, path in modules.items():
        # an import of pkg.mod.attr is an edge to pkg.mod (the longest module prefix)
        targets = set()
        for imported in _imports(path):
            parts = imported.split(".")
            for k in range(len(parts), 0, -1):
                candidate = ".".join(parts[:k])
                if candidate in modules:
                    if candidate != name:
                        targets.add(candidate)
                    break
        edges[name] = targets
    return edges


def test_the_walk_sees_the_package(graph):
    assert "pps_bt.control.controller" in graph
    assert "pps_bt.kernels.control" in graph["pps_bt.control.controller"]
    assert len(graph) > 80


def test_no_import_cycles(graph):
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                pytest.fail(f"import cycle: {' -> '.join(cycle)}")
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


@pytest.mark.parametrize("package", LIBRARIES)
def test_library_packages_import_no_sim_experiments_or_plotting(package):
    bad = []
    for path in (ROOT / package).rglob("*.py"):
        for imported in _imports(path):
            if imported.startswith(FORBIDDEN):
                bad.append(f"{path.relative_to(ROOT.parent)} imports {imported}")
    assert not bad, "\n".join(bad)


def test_kernels_are_a_leaf(graph):
    for name, targets in graph.items():
        if name.startswith("pps_bt.kernels"):
            outside = [t for t in targets if not t.startswith("pps_bt.kernels")]
            assert not outside, f"{name} imports {outside}"
