"""Scenario files of the testbeds beside the plant: built-ins, TOML reading and ``extends``.

The taxi and the trash task read their scenarios the same way: a built-in name (a
``data/*.toml`` file of the testbed's package, ``testbeds/taxi/data/`` for the taxi) or a
TOML path, ``extends`` resolved relative to the file (or by built-in name), one level of
tables merged key by key; every error is a ``fms.scenario.ScenarioError`` naming the file and
key.
"""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Callable
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, TypeVar

from fms.scenario import ScenarioError

MAX_EXTENDS_DEPTH = 16
"""How deep ``extends`` may nest before the chain is refused."""

T = TypeVar("T")


def fail(key: str, rule: str) -> ScenarioError:
    """The error for ``key`` breaking ``rule`` (``"<key> <rule>"``)."""
    return ScenarioError(f"{key} {rule}", key=key)


def unknown_key(
    key: str, allowed: tuple[str, ...], testbed: str, prefix: str = ""
) -> ScenarioError:
    """The error for a key the ``testbed``'s scenarios do not have, with a "did you mean"."""
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f"; did you mean {prefix}{close[0]!r}?" if close else ""
    names = ", ".join(prefix + name for name in allowed)
    return fail(f"{prefix}{key}", f"is not a {testbed} scenario key{hint} (allowed: {names})")


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``, tables merged one level deep."""
    merged = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def _read(text: str, label: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"not valid TOML: {error}", source=label) from None


class ScenarioFiles:
    """One testbed's scenario files.

    Args:
        package: the testbed's package; its built-ins are the package's ``data/*.toml``.
        testbed: the testbed's name, for messages.
    """

    def __init__(self, package: str, testbed: str) -> None:
        self.package = package
        self.testbed = testbed

    def _data(self) -> Traversable:
        return resources.files(self.package).joinpath("data")

    def builtin(self) -> list[str]:
        """The built-in scenarios, by name."""
        return sorted(
            entry.name.removesuffix(".toml")
            for entry in self._data().iterdir()
            if entry.name.endswith(".toml")
        )

    def load(self, source: str | Path, from_dict: Callable[[dict[str, Any]], T]) -> T:
        """``from_dict`` of the resolved scenario ``source``, errors naming its file."""
        builtin = isinstance(source, str) and source in self.builtin()
        label = f"{source}.toml" if builtin else str(source)
        try:
            return from_dict(self.resolve(source))
        except ScenarioError as error:
            raise error.with_source(label) from None

    def resolve(self, source: str | Path, depth: int = 0) -> dict[str, Any]:
        """The scenario's table with ``extends`` resolved (its own keys over its base's)."""
        if depth > MAX_EXTENDS_DEPTH:
            raise ScenarioError(
                f"extends nests deeper than {MAX_EXTENDS_DEPTH} files", key="extends"
            )
        builtins = self.builtin()
        here: Path | None = None
        if isinstance(source, str) and source in builtins:
            label = f"{source}.toml"
            text = self._data().joinpath(label).read_text(encoding="utf-8")
            data = _read(text, label)
        else:
            path = Path(source)
            label = str(path)
            try:
                text = path.read_text(encoding="utf-8")
            except OSError as error:
                raise ScenarioError(
                    f"cannot read scenario ({error.strerror or error}); built-in "
                    f"{self.testbed} scenarios: {', '.join(builtins)}",
                    source=label,
                ) from None
            data = _read(text, label)
            here = path.parent
        base = data.pop("extends", None)
        if base is None:
            return data
        if not isinstance(base, str):
            raise ScenarioError("extends must be a string", key="extends", source=label)
        if base in builtins or here is None:
            parent = self.resolve(base, depth + 1)
        else:
            parent = self.resolve(here / base, depth + 1)
        return merge(parent, data)
