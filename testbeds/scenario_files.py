"""Scenario files of the testbeds beside the plant: the scenario-file loader for a package.

The taxi and the trash task read their scenarios with ``fms.loader``, the loader the plant's
scenarios use: a built-in name (a ``data/*.toml`` file of the testbed's package,
``testbeds/taxi/data/`` for the taxi) or a TOML path, ``extends`` naming a built-in or a path
relative to the file, tables merged key by key at every depth, unknown keys refused by name
with the closest suggested. Every error is a ``fms.scenario.ScenarioError`` naming the file
and key. This module is how a testbed package reaches the loader (a testbed imports only the
testbed base, the MAXQ core and itself).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

from fms.loader import ScenarioFiles as _Files
from fms.loader import check_testbed, coerce, describe, merge, unknown_key
from fms.scenario import ScenarioError

__all__ = [
    "ScenarioFiles",
    "check_table",
    "describe",
    "fail",
    "merge",
    "testbed_key",
    "typed",
    "unknown",
]

T = TypeVar("T")


def fail(key: str, rule: str) -> ScenarioError:
    """The error for ``key`` breaking ``rule`` (``"<key> <rule>"``)."""
    return ScenarioError(f"{key} {rule}", key=key)


def unknown(key: str, allowed: Iterable[str], prefix: str = "") -> ScenarioError:
    """The error for ``key`` of the table ``prefix`` (``"reward."``) that is none of
    ``allowed``, with a "did you mean"."""
    error = unknown_key(f"{prefix}{key}", key, allowed, error=ScenarioError)
    assert isinstance(error, ScenarioError)
    return error


def typed(value: Any, expected: type, key: str) -> Any:
    """``value`` checked against the declared type ``expected`` (``fms.loader.coerce``)."""
    return coerce(value, expected, key, error=ScenarioError)


def check_table(value: Any, key: str, allowed: Iterable[str]) -> dict[str, Any]:
    """``value``, which must be a table whose keys are among ``allowed``."""
    if not isinstance(value, dict):
        raise fail(key, f"must be a table (got {describe(value)})")
    allowed = tuple(allowed)
    for name in value:
        if name not in allowed:
            raise unknown(name, allowed, prefix=f"{key}.")
    return value


def testbed_key(value: Any, testbed: str) -> None:
    """A scenario's ``testbed`` key, which must name ``testbed``."""
    check_testbed(value, error=ScenarioError)
    if value != testbed:
        raise fail("testbed", f"must be {testbed!r} here (got {value!r})")


class ScenarioFiles:
    """One testbed's scenario files.

    Args:
        package: the testbed's package; its built-ins are the package's ``data/*.toml``.
    """

    def __init__(self, package: str) -> None:
        self.package = package
        self.files = _Files(package, "data", error=ScenarioError)

    def builtin(self) -> list[str]:
        """The built-in scenarios, by name."""
        return self.files.builtin()

    def load(self, source: str | Path, from_dict: Callable[[dict[str, Any]], T]) -> T:
        """``from_dict`` of the resolved scenario ``source``, errors naming its file."""
        label = self.files.source_label(source)
        data = self.files.read(source)
        try:
            return from_dict(data)
        except ScenarioError as error:
            raise error.with_source(label) from None
