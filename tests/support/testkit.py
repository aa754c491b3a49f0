"""Helpers the test modules share, importable as ``testkit`` (pytest's ``pythonpath``).

Fixtures shared by a test package live in its ``conftest.py``; plain functions and classes
that tests call live here, once.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fms.layout import load_layout
from fms.plant import Plant
from fms.scenario import load_scenario


def add_parts(plant: Plant, part_type: int, count: int) -> None:
    """Put ``count`` parts of ``part_type`` (1-based) in the warehouse, as arrivals do."""
    i = part_type - 1
    for _ in range(count):
        plant.warehouse[i].append(plant.now)
    plant.parts_arrived += count
    plant._refresh_material(i)


def add_assemblies(plant: Plant, part_type: int, count: int) -> None:
    """Put ``count`` finished assemblies at P``part_type``, as the machine does."""
    i = part_type - 1
    for _ in range(count):
        plant.output_buffer[i].append((0.0, 0.0))
    plant.parts_arrived += count
    plant._refresh_assembly(i)


class IdleController:
    """A primitive-level controller that idles every AGV (a plant to observe, unchanged)."""

    level = "primitive"

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Nothing to bind."""

    def decide(self, agv: int) -> int:
        """Idle."""
        return 4


def idle_plant(scenario: str = "paper") -> Plant:
    """The built-in ``scenario``'s plant at its start, every AGV idling, seed 1."""
    s = load_scenario(scenario)
    return Plant(s, load_layout(s.layout), IdleController(), seed=1)  # type: ignore[arg-type]


def one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``fms-bench argv``; assert exit 2 with one line on stderr and no traceback; return
    the line without its ``fms-bench: error:`` prefix."""
    from fms_bench.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith("fms-bench: error: "), err
    return err.strip().removeprefix("fms-bench: error: ")


ROOT = Path(__file__).resolve().parents[2]
"""The repository root."""


def run_example(name: str, *args: str) -> subprocess.CompletedProcess[str]:
    """Run ``examples/<name>`` as a user does from the repository root (with it on the
    import path); assert it exits 0 and return what it printed."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH", "")]))
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / name), *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return done
