"""The packages' dependencies point one way: reports and the runner above the deciders,
the deciders above the model (``fms``), and the MAXQ core below any domain.

Every import statement counts, module level or inside a function: an import deferred to a
call still ties the packages together.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FORBIDDEN = {
    "fms": {"testbeds", "dispatchers", "learners", "fms_bench", "reports"},
    "testbeds": {"dispatchers", "learners", "fms_bench", "reports"},
    "dispatchers": {"learners", "fms_bench", "reports"},
    "learners": {"fms_bench", "reports"},
    "reports": {"fms_bench", "testbeds", "dispatchers", "learners"},
}
"""Package -> the top-level packages none of its modules may import."""


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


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
    # The plant, the deciders and the domains' task graphs (AGVs, taxi) are all above it.
    domains = ("fms", "testbeds", "dispatchers", "learners.agv", "learners.taxi")
    modules = sorted((ROOT / "learners" / "maxq").glob("*.py"))
    assert len(modules) > 1  # a package, one concept per module
    names = set().union(*(_imports(path) for path in modules))
    assert [n for n in names if n in ("fms", "testbeds") or n.startswith(domains)] == []


def test_the_checker_sees_deferred_imports(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from reports.plant_figure import draw_plant\n")
    assert _imports(module) == {"reports.plant_figure"}
