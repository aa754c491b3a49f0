"""The packages' dependencies point one way: reports and the runner above the deciders,
the deciders above the model (``fms``), and the MAXQ core below any domain. A testbed is one
package that imports only the MAXQ core, the testbed base and itself; and no module-level
import cycle exists among the project's modules. Below them all sits ``user_errors``, the base
class of every user's mistake: it imports nothing of the project, and every package may import
it.

For the layering rules every import statement counts, module level or inside a function: an
import deferred to a call still ties the packages together. For the cycles only module-level
imports count (see :func:`test_no_module_level_import_cycle`).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PACKAGES = ("fms", "testbeds", "dispatchers", "learners", "fms_bench", "reports", "user_errors")
"""The project's top-level packages."""

FORBIDDEN = {
    "fms": {"testbeds", "dispatchers", "learners", "fms_bench", "reports"},
    "testbeds": {"dispatchers", "fms_bench", "reports"},
    "dispatchers": {"testbeds", "learners", "fms_bench", "reports"},
    "learners": {"testbeds", "fms_bench", "reports"},
    "reports": {"fms_bench", "testbeds", "dispatchers", "learners"},
    # The bottom of the order: the plant, the learners' core and the testbeds raise its
    # UserError, so it may import none of them.
    "user_errors": {"fms", "testbeds", "dispatchers", "learners", "fms_bench", "reports"},
}
"""Package -> the top-level packages none of its modules may import."""

LEARNERS_CORE = (
    "learners.maxq",
    "learners.schedules",
    "learners.policy",
    "learners.flatq",
    "learners.config",
    "learners.team",
)
"""The learners' domain-free core (a name here covers a module or a package and its modules)."""

TESTBED_BASE = ("testbeds", "testbeds.base", "testbeds.scenario_files")
"""The testbed base: the table of testbeds, the plug's protocol, the scenario files."""

NEUTRAL = ("user_errors",)
"""Packages of no domain, which the learners' core and the testbeds may import too: the base
class of the user's mistakes (a policy file that does not fit is one, and the core reads
policy files)."""


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _names(node: ast.Import | ast.ImportFrom, module: str, path: Path) -> set[str]:
    """The modules an import statement names: ``import a.b`` names ``a.b``; ``from a import
    b`` names ``a`` and, for the cycle check, ``a.b`` if that is a module of the project."""
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    if node.level:  # relative: resolved against the importing module's package
        package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        base = package[: len(package) - node.level + 1]
        source = ".".join([*base, *([node.module] if node.module else [])])
    else:
        source = node.module or ""
    return {source} | {f"{source}.{alias.name}" for alias in node.names}


def _imports(path: Path) -> set[str]:
    """Every module an import anywhere in the file names (deferred ones included), reduced to
    the names the statements spell (``from a import b`` gives ``a``)."""
    names = set()
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


def _module_level(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements that run when the module is imported: the module's body with
    its ``if``, ``try`` and ``with`` blocks and its class bodies, but not function bodies
    nor ``if TYPE_CHECKING:`` blocks (which never run)."""
    stack: list[ast.AST] = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If):
            test = node.test
            checking = isinstance(test, ast.Name) and test.id == "TYPE_CHECKING"
            checking |= isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
            stack.extend(node.orelse if checking else [*node.body, *node.orelse])
        elif isinstance(node, ast.Try):
            stack.extend([*node.body, *node.orelse, *node.finalbody])
            for handler in node.handlers:
                stack.extend(handler.body)
        elif isinstance(node, ast.With | ast.ClassDef):
            stack.extend(node.body)


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _project(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    """Module name -> file, for every module of ``packages`` under ``root``."""
    return {
        _module_name(path, root): path
        for package in packages
        for path in sorted((root / package).rglob("*.py"))
    }


def import_graph(root: Path, packages: tuple[str, ...]) -> dict[str, set[str]]:
    """Module -> the project's modules its module-level imports name (itself left out)."""
    modules = _project(root, packages)
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        named: set[str] = set()
        for node in _module_level(_tree(path)):
            named |= _names(node, module, path)
        graph[module] = {name for name in named if name in modules and name != module}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The graph's import cycles: its strongly connected components of more than one module
    (Tarjan's algorithm, iterative), each sorted, sorted by their first module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return sorted(found)


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _under(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == prefix or name.startswith(prefix + ".") for prefix in prefixes)


def _project_import(name: str) -> bool:
    return name.split(".")[0] in PACKAGES


TESTBED_PACKAGES = sorted(path.parent.name for path in (ROOT / "testbeds").glob("*/__init__.py"))
"""The testbeds that are packages of their own (``testbeds/<name>/``)."""


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_package_imports_one_above_it(package: str) -> None:
    wrong = [
        f"{path.relative_to(ROOT)} imports {name}"
        for path in _modules(package)
        for name in sorted(_imports(path))
        if name.split(".")[0] in FORBIDDEN[package]
    ]
    assert wrong == []


def test_the_maxq_core_knows_no_domain() -> None:
    # The plant, the deciders, the testbeds and the AGV task graph are all above the core;
    # the core's modules import one another (and the base class of user errors) only.
    paths = [
        path for path in _modules("learners") if _under(_module_name(path, ROOT), LEARNERS_CORE)
    ]
    assert {_module_name(path, ROOT) for path in paths} >= set(LEARNERS_CORE)
    wrong = [
        f"{path.relative_to(ROOT)} imports {name}"
        for path in paths
        for name in sorted(_imports(path))
        if _project_import(name) and not _under(name, (*LEARNERS_CORE, *NEUTRAL))
    ]
    assert wrong == []


@pytest.mark.parametrize("testbed", TESTBED_PACKAGES)
def test_a_testbed_imports_only_the_core_the_base_and_itself(testbed: str) -> None:
    allowed = (*LEARNERS_CORE, *NEUTRAL, f"testbeds.{testbed}")
    wrong = [
        f"{path.relative_to(ROOT)} imports {name}"
        for path in _modules(f"testbeds/{testbed}")
        for name in sorted(_imports(path))
        if _project_import(name) and not (name in TESTBED_BASE or _under(name, allowed))
    ]
    assert wrong == []


def test_the_taxi_and_the_trash_task_are_testbed_packages() -> None:
    assert {"taxi", "trash"} <= set(TESTBED_PACKAGES)


def test_the_testbed_base_and_the_plants_plug_import_no_learner_nor_testbed() -> None:
    # Only a testbed package may use the learners' core; the base names the testbeds by
    # "module:attribute" strings, never by import.
    testbed_packages = tuple(f"testbeds.{name}" for name in TESTBED_PACKAGES)
    wrong = [
        f"{path.relative_to(ROOT)} imports {name}"
        for path in sorted((ROOT / "testbeds").glob("*.py"))
        for name in sorted(_imports(path))
        if name.split(".")[0] == "learners" or _under(name, testbed_packages)
    ]
    assert wrong == []


def test_no_module_level_import_cycle() -> None:
    """No cycle among the module-level imports of the project's modules.

    An edge runs from a module to each project module its module-level imports name
    (:func:`_module_level`); ``from a import b`` names ``a.b`` too when that is a module.
    Imports inside functions are left out: such an import runs when the function is called,
    after the modules it names have loaded, which is how a load-order cycle is broken (the
    package ``reports`` defers ``reports.build`` so, and ``reports.build`` imports
    ``ReportError`` from ``reports``). The parent packages a dotted import loads first
    (``testbeds`` for ``testbeds.taxi.sim``) are not edges either: Python registers a
    package before its submodules run.
    """
    assert cycles(import_graph(ROOT, PACKAGES)) == []


def test_the_checker_sees_deferred_imports(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from reports.plant_figure import draw_plant\n")
    assert _imports(module) == {"reports.plant_figure"}


def test_the_cycle_check_finds_a_cycle_and_ignores_deferred_imports(tmp_path: Path) -> None:
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from pkg import b\n")
    (package / "b.py").write_text("import pkg.c\n")
    (package / "c.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    import pkg.d\n"
        "try:\n    from pkg.a import x\nexcept ImportError:\n    pass\n"
    )
    (package / "d.py").write_text("def f():\n    import pkg.c\n\nclass K:\n    import pkg.e\n")
    (package / "e.py").write_text("")
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.d"] == {"pkg.e"}  # the function's import left out, the class body's in
    assert graph["pkg.c"] == {"pkg.a"}  # the TYPE_CHECKING block left out
    assert cycles(graph) == [["pkg.a", "pkg.b", "pkg.c"]]
