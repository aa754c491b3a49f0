"""Shared fixtures of the fms_bench tests: the test plugins, registered once per session."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from dispatchers import register, registered

HERE = Path(__file__).resolve().parent
PLUGINS = {
    "boom-v0": "fms_bench_test_plugins:Boom",
    "interrupting-v0": "fms_bench_test_plugins:Interrupting",
    "dying-v0": "fms_bench_test_plugins:Dying",
    "tiny-learner-v0": "fms_bench_test_plugins:TinyLearner",
    "save-fails-v0": "fms_bench_test_plugins:SaveFails",
    "no-zones-v0": "fms_bench_test_plugins:NoZones",
}


@pytest.fixture(scope="session")
def test_plugins() -> list[str]:
    """Register the test dispatchers (importable by forked pool workers too)."""
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    known = {spec.id for spec in registered()}
    for spec_id, entry_point in PLUGINS.items():
        if spec_id not in known:
            register(spec_id, entry_point, summary="test plugin", family="plugin", source="tests")
    return list(PLUGINS)
