"""The learners' hot modules run compiled where the package was installed compiled.

``pip install .`` compiles them with mypyc (``setup.py``); CI installs that way, so these
tests and every learner test run the compiled agent. ``FMS_BENCH_COMPILE=0`` (at install,
and here) says the source was installed on purpose.
"""

from __future__ import annotations

import os

import pytest

from fms_bench import compiled


def test_the_installed_learners_are_compiled() -> None:
    if os.environ.get("FMS_BENCH_COMPILE") == "0":
        pytest.skip("FMS_BENCH_COMPILE=0: the learners were installed as source")
    found = {module: compiled.compiled(module) for module in compiled.HOT_MODULES}
    assert all(found.values()), (
        f"not compiled: {[m for m, flag in found.items() if not flag]} (installed with "
        "FMS_BENCH_COMPILE=0, or an editable install whose extensions were removed? "
        "Reinstall, or set FMS_BENCH_COMPILE=0 to test the source)"
    )
    assert compiled.describe() == "compiled (mypyc)"


def test_the_compiled_agent_is_a_native_class() -> None:
    # A native class keeps its attributes in a C struct: no instance __dict__. The speed
    # comes from there; a class that fell back to a Python class would still run, slowly.
    if not compiled.compiled("learners.maxq.fast"):
        pytest.skip("the learners were installed as source")
    from learners.maxq import HierarchicalAgent

    assert "__dict__" not in dir(HierarchicalAgent), (
        "HierarchicalAgent instances have a __dict__: not compiled as a native class"
    )
