"""The build's one step beyond pyproject.toml: the learners' hot modules compiled with mypyc.

The modules in ``COMPILED`` are plain, type-annotated Python; mypyc (part of mypy, a build
requirement in pyproject.toml) turns each into a C extension that makes exactly the same
updates, draws and choices, about twice as fast (docs/learners.md, "Speed"). The Python
source stays the reference: ``FMS_BENCH_COMPILE=0 pip install .`` installs it uncompiled
(a machine without a C compiler, or an editable install whose learner modules you edit:
an extension built in place would shadow the edited source).
"""

from __future__ import annotations

import os

from setuptools import setup

COMPILED = [
    "learners/maxq",
    "learners/agv.py",
    "learners/agv_dispatchers.py",
    "testbeds/taxi/graph.py",
    "testbeds/taxi/learners.py",
    "fms/plant/state.py",
    "fms/plant/requests.py",
    "fms/plant/machines.py",
    "fms/plant/agvs.py",
    "fms/plant/draws.py",
    "fms/plant/model.py",
    "fms/run.py",
    "fms/envs/core.py",
    "fms/envs/aec_turns.py",
]
"""What mypyc compiles: the MAXQ agent, the two testbeds' task graphs and glue, the plant
(``fms/plant/``; its error class, ``fms/plant/errors.py``, stays Python), and what the RL
environments step through: ``fms.run`` (``simulate`` and the ``Stepper``) and
``fms.envs.core`` (the ``Observer``). The environments' own classes stay Python: they derive
from Gymnasium's and PettingZoo's, which mypyc cannot compile a subclass of; the AEC
environment's hot methods come from compiled first bases (``fms.envs.aec_turns``)."""

ext_modules = []
if os.environ.get("FMS_BENCH_COMPILE", "1") != "0":
    from mypyc.build import mypycify

    # The build environment has none of the runtime dependencies (numpy and the rest type as
    # Any there), so the type: ignore comments they make necessary are unused at build time.
    # group_name: the shared library the extensions load is named for the project
    # (fms_bench_learners__mypyc), not for a hash of the module list.
    ext_modules = mypycify(
        ["--no-warn-unused-ignores", *COMPILED], opt_level="3", group_name="fms_bench_learners"
    )

setup(ext_modules=ext_modules)
