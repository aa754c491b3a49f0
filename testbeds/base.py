"""What every testbed provides: the plug the runner drives (``docs/testbeds.md``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from fms.scenario import ScenarioError as ScenarioError  # every scenario loader's error

ProgressCallback = Callable[[float], None]
"""Called with the horizon reached (the testbed's own unit), a few dozen times per run."""


class TestbedError(ScenarioError):
    """A scenario names a testbed that does not exist, or a dispatcher that cannot run on it."""

    __test__ = False  # not a pytest test class, whatever its name


@dataclass(frozen=True)
class Outcome:
    """What one simulated run produced, the same for every testbed.

    Attributes:
        summary: the run's figures by metric name (JSON-serialisable values). Always holds
            ``testbed``, ``horizon_unit``, ``primitive_actions`` (every primitive action of
            every agent, for the speed figures), and ``headline`` (the name of the measure
            tables lead with) with its value ``headline_value``.
        columns: the names of the time-series columns, the first being the clock.
        rows: one tuple per sampling window, in ``columns`` order.
    """

    summary: dict[str, Any]
    columns: tuple[str, ...]
    rows: list[tuple[float, ...]]


class Testbed(Protocol):
    """A simulator the runner can drive. See ``docs/testbeds.md``.

    Attributes:
        name: the value of a scenario file's ``testbed`` key.
        horizon_unit: what ``--horizon`` counts (``"s"`` of simulated time, ``"steps"``).
        baselines: the non-learning dispatcher ids ``fms-bench evaluate`` compares frozen
            learners with by default (empty: the registry's industrial rules, the plant's).

    Optional: ``default_horizon``; ``traces = True`` for a testbed whose ``simulate`` also
    takes ``trace_path`` (``fms-bench run --trace``; the runner passes it only then); and
    ``counts(scenario)``, the counts by name that ``fms-bench reproduce`` sets beside the
    paper's (its ``[[counts]]`` experiments).
    """

    name: str
    horizon_unit: str
    baselines: tuple[str, ...]

    def builtin_scenarios(self) -> list[str]:
        """The names of the testbed's built-in scenarios."""
        ...

    def load_scenario(self, source: str | Path) -> Any:
        """A built-in name or a TOML path to a resolved, validated scenario object."""
        ...

    def scenario_to_toml(self, scenario: Any) -> str:
        """The resolved scenario as TOML that ``load_scenario`` reads back to an equal one."""
        ...

    def check(self, scenario: Any, source: str) -> None:
        """Everything that can be checked before a run (files the scenario names)."""
        ...

    def agents(self, scenario: Any) -> int:
        """How many agents decide (AGVs, taxis): a policy fits only the same count."""
        ...

    def factory_for(
        self, dispatcher_id: str, factory: Callable[..., Any]
    ) -> tuple[Callable[..., Any], dict[str, Any]]:
        """The class or factory that builds ``dispatcher_id``'s controller here, and the
        kwargs that replace the registry's defaults; ``TestbedError`` if it cannot run here.

        Args:
            dispatcher_id: the registered, versioned id.
            factory: its registered entry point, loaded.
        """
        ...

    def controller(
        self, dispatcher_id: str, factory: Callable[..., Any], kwargs: Mapping[str, Any]
    ) -> Any:
        """The controller the registered ``dispatcher_id`` names on this testbed.

        Args:
            dispatcher_id: the registered, versioned id.
            factory: its registered entry point, loaded.
            kwargs: the registry's defaults and the user's settings, merged.
        """
        ...

    def simulate(
        self,
        scenario: Any,
        controller: Any,
        *,
        seed: int,
        horizon: float,
        debug: bool = False,
        progress: ProgressCallback | None = None,
    ) -> Outcome:
        """Run ``scenario`` for ``horizon`` with ``controller`` deciding; seeded by ``seed``."""
        ...


def check_names(names: Sequence[str]) -> None:
    """Built-in scenario names are unique across testbeds (one ``--scenario`` namespace)."""
    if len(set(names)) != len(names):
        raise ValueError(f"built-in scenario names repeat across testbeds: {sorted(names)}")


def controller_entry(
    dispatcher_id: str, controllers: Mapping[str, tuple[str, dict[str, Any]]], testbed: str
) -> tuple[Callable[..., Any], dict[str, Any]]:
    """The controller class a testbed's ``controllers`` table names for ``dispatcher_id``
    (``"module:attribute"``, imported now) and the kwargs that replace the registry's plant
    defaults; a dispatcher the table lacks is a ``TestbedError`` naming the allowed ones."""
    import importlib

    name = dispatcher_id.rsplit("-v", 1)[0]
    if name not in controllers:
        allowed = ", ".join(sorted(controllers))
        raise TestbedError(
            f"dispatcher {dispatcher_id!r} does not run on the {testbed} (allowed: {allowed})"
        )
    entry, defaults = controllers[name]
    module, _, attribute = entry.partition(":")
    return getattr(importlib.import_module(module), attribute), dict(defaults)
