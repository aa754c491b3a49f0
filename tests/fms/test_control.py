"""fms.control sits below the plant: no module of fms imports one that imports it back."""

from __future__ import annotations

import ast
from pathlib import Path

import fms
from fms.control import ControllerError, Decider, Level
from fms.plant import Controller, Plant

PACKAGE = Path(fms.__file__).resolve().parent


def _fms_imports(path: Path) -> set[str]:
    """The fms modules ``path`` imports anywhere, ``if TYPE_CHECKING:`` blocks included."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        found.update(name for name in names if name == "fms" or name.startswith("fms."))
    return found


def _module_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        graph[name] = _fms_imports(path) - {name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    cycles: list[list[str]] = []
    for start in sorted(graph):
        stack = [(start, [start])]
        while stack:
            node, path = stack.pop()
            for nxt in sorted(graph.get(node, ())):
                if nxt == start:
                    cycles.append(path)
                elif nxt not in path and nxt > start:  # each cycle once, from its least module
                    stack.append((nxt, [*path, nxt]))
    return cycles


def test_no_fms_module_imports_one_that_imports_it_back() -> None:
    graph = _module_graph()
    assert "fms.plant" in graph["fms.run"]  # the graph is read at all
    assert _cycles(graph) == []


def test_control_imports_nothing_of_fms() -> None:
    assert _fms_imports(PACKAGE / "control.py") == set()


def test_the_controller_protocol_sits_with_the_plant_it_binds_to() -> None:
    assert Controller.__module__ == Plant.__module__ == "fms.plant.model"
    assert Level.__module__ == ControllerError.__module__ == Decider.__module__ == "fms.control"
