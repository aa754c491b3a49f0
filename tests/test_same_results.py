"""scripts/same_results.py: what it counts as a difference."""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def script() -> Iterator[ModuleType]:
    spec = importlib.util.spec_from_file_location("same_results", ROOT / "scripts/same_results.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    yield module
    module.MEASURES.clear()
    module.MEASURES_SEEN.clear()


def test_a_declared_measure_is_counted_not_reported(script: ModuleType) -> None:
    old = {"score": 1.5, "dispatcher_stats": {"table_entries": 7, "table_bytes": 100}}
    new = {"score": 1.5, "dispatcher_stats": {"table_entries": 7, "table_bytes": 180}}
    assert script.differing(old, new) == [
        "dispatcher_stats: {'table_entries': 7, 'table_bytes': 100} -> "
        "{'table_entries': 7, 'table_bytes': 180}"
    ]
    script.MEASURES.add("table_bytes")
    assert script.differing(old, new) == []
    assert script.MEASURES_SEEN == {"table_bytes": 1}


def test_a_measure_hides_nothing_else(script: ModuleType) -> None:
    script.MEASURES.add("table_bytes")
    old = {"dispatcher_stats": {"table_entries": 7, "table_bytes": 100}}
    new = {"dispatcher_stats": {"table_entries": 8, "table_bytes": 100}}
    assert script.differing(old, new) == [
        "dispatcher_stats: {'table_entries': 7} -> {'table_entries': 8}"
    ]
    assert script.MEASURES_SEEN == {}
