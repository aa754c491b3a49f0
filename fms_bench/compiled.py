"""Which of the learners' hot modules run compiled (mypyc, at install: ``setup.py``).

``pip install .`` compiles the modules ``setup.py`` lists into C extensions that make the
same updates, draws and choices as their Python source (docs/learners.md, "Speed");
``FMS_BENCH_COMPILE=0 pip install .`` leaves them as source. The benchmarks print which
ran, since their figures depend on it.
"""

from __future__ import annotations

import importlib
from pathlib import Path

HOT_MODULES = (
    "learners.maxq.fast",
    "learners.maxq.fast_steps",
    "learners.agv",
    "testbeds.taxi.graph",
    "fms.plant.agvs",
)
"""A module of each group ``setup.py`` compiles: the MAXQ agent, the AGV graph, the taxi's,
the plant."""


def compiled(module: str) -> bool:
    """Whether ``module`` was imported from a compiled extension, not its ``.py`` source."""
    path = importlib.import_module(module).__file__
    return path is not None and Path(path).suffix != ".py"


def describe() -> str:
    """One line for a benchmark's header: ``compiled (mypyc)``, ``Python source``, or the
    modules that are compiled where only some are."""
    flags = {module: compiled(module) for module in HOT_MODULES}
    if all(flags.values()):
        return "compiled (mypyc)"
    if not any(flags.values()):
        return "Python source (not compiled)"
    return "partly compiled: " + ", ".join(m for m, flag in flags.items() if flag)
