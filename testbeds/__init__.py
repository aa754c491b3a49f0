"""The testbeds: one small table of simulators the runner can drive, the plant among them.

A testbed is a plug (``docs/testbeds.md``): it reads its own scenario files, lists its
built-in scenarios, writes a resolved scenario back as TOML, declares the controllers the
registered dispatcher ids build on it (:class:`~testbeds.base.Controllers`), and simulates
"this scenario with this controller, seed and horizon", returning an
:class:`~testbeds.base.Outcome` (a summary and a time series whose columns carry their metric
names). Sweeps, resume, Dask, policy files and reports
never ask which testbed a run belongs to; they call these functions.

A scenario file names its testbed with a top-level ``testbed = "<name>"`` key; a file without
one belongs to the testbed of the scenario it ``extends``, and otherwise to the plant
(``"plant"``), so every plant scenario written before testbeds existed still loads. The
plant's old names (``"fms"``, ``"agv"``) are refused with one line giving the new one.
"""

from __future__ import annotations

import difflib
import importlib
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

from fms.loader import looks_like_path, renamed_testbed
from testbeds.base import Outcome, Testbed, TestbedError

__all__ = [
    "DEFAULT",
    "TESTBEDS",
    "Outcome",
    "Testbed",
    "TestbedError",
    "builtin_scenarios",
    "get",
    "load_scenario",
    "of",
    "testbed_name",
]

DEFAULT = "plant"
"""The testbed of a scenario that names none: the manufacturing plant."""

TESTBEDS: dict[str, str] = {
    "plant": "testbeds.plant:TESTBED",
    "taxi": "testbeds.taxi:TESTBED",
    "trash": "testbeds.trash:TESTBED",
}
"""Testbed name -> ``"module:attribute"`` of its :class:`Testbed` (imported when needed)."""


@cache
def get(name: str) -> Testbed:
    """The testbed called ``name``; ``TestbedError`` naming the allowed ones otherwise."""
    if name not in TESTBEDS:
        renamed = renamed_testbed(name)
        if renamed is not None:
            raise TestbedError(renamed, key="testbed")
        allowed = ", ".join(sorted(TESTBEDS))
        raise TestbedError(f"testbed = {name!r} is not a testbed (allowed: {allowed})")
    module, _, attribute = TESTBEDS[name].partition(":")
    testbed: Testbed = getattr(importlib.import_module(module), attribute)
    return testbed


def of(scenario: Any) -> Testbed:
    """The testbed a resolved scenario object belongs to (its ``testbed`` attribute)."""
    return get(getattr(scenario, "testbed", DEFAULT))


def builtin_scenarios() -> list[str]:
    """Every testbed's built-in scenario names, the plant's first."""
    names: list[str] = []
    for name in TESTBEDS:
        names.extend(get(name).builtin_scenarios())
    return names


def _builtin_owner(name: str) -> str | None:
    for testbed in TESTBEDS:
        if name in get(testbed).builtin_scenarios():
            return testbed
    return None


def testbed_name(source: str | Path, _depth: int = 0) -> str:
    """Which testbed the scenario ``source`` (a built-in name or a TOML path) belongs to.

    Read from the file's ``testbed`` key, else from the scenario it ``extends``, else
    ``DEFAULT``. A file that cannot be read is left to the plant's loader, whose message
    names it.
    """
    if isinstance(source, str):
        owner = _builtin_owner(source)
        if owner is not None:
            return owner
    path = Path(source)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return DEFAULT
    named = data.get("testbed")
    if named is not None:
        renamed = renamed_testbed(named)
        if renamed is not None:
            raise TestbedError(renamed, key="testbed", source=str(path))
        if not isinstance(named, str) or named not in TESTBEDS:
            allowed = ", ".join(sorted(TESTBEDS))
            raise TestbedError(
                f"testbed = {named!r} is not a testbed (allowed: {allowed})",
                key="testbed",
                source=str(path),
            )
        return named
    base = data.get("extends")
    if isinstance(base, str) and _depth < 16:
        owner = _builtin_owner(base)
        if owner is not None:
            return owner
        return testbed_name(path.parent / base, _depth + 1)
    return DEFAULT


def load_scenario(source: str | Path) -> Any:
    """Load a scenario of any testbed from a built-in name or a TOML file.

    Raises:
        ScenarioError: the testbed's loader refused it (one line naming file and key).
        TestbedError: the file names an unknown testbed.
    """
    if (
        isinstance(source, str)
        and not (looks_like_path(source) or Path(source).is_file())
        and _builtin_owner(source) is None
    ):
        raise _unknown_builtin(source)
    return get(testbed_name(source)).load_scenario(source)


def _unknown_builtin(name: str) -> TestbedError:
    """A name that is no testbed's built-in scenario: every testbed's, the closest first."""
    names = [n for testbed in TESTBEDS for n in get(testbed).builtin_scenarios()]
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ";"
    listed = "; ".join(
        f"{testbed}: {', '.join(get(testbed).builtin_scenarios())}" for testbed in TESTBEDS
    )
    return TestbedError(
        f"unknown built-in scenario {name!r}{hint} built-ins ({listed}) "
        "(or give a path to a .toml file)"
    )
