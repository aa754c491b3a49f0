"""What every testbed provides: the plug the runner drives (``docs/testbeds.md``)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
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


@dataclass(frozen=True)
class Controller:
    """What one registered dispatcher id builds on a testbed (``docs/testbeds.md`` section 2.1).

    Attributes:
        dispatcher: the registered, versioned id (``coop-hrl-v0``).
        entry_point: ``"module:attribute"`` of the class or factory that builds the
            controller on this testbed, imported when a run needs it.
        kwargs: what the id means here, in place of the registry's defaults (which are the
            plant's: ``mode`` of the AGV learners); a user's setting cannot change them.
    """

    dispatcher: str
    entry_point: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def load(self) -> Callable[..., Any]:
        """Import the entry point and return it."""
        module, _, attribute = self.entry_point.partition(":")
        factory: Callable[..., Any] = getattr(importlib.import_module(module), attribute)
        return factory


class Controllers:
    """The controllers a testbed declares: which registered dispatcher ids run on it, and
    what each builds there (``docs/testbeds.md`` section 2.1).

    One registry (``dispatchers.registry``) names every dispatcher; each testbed declares
    the ids that run on it. An id the declaration lacks does not run on the testbed, unless
    ``registered=True``: then the registry's own entry point builds the controller, as on
    the plant, where every plugin dispatcher runs; an entry point that names another testbed
    (its class's ``testbed`` attribute) is refused there.

    Args:
        testbed: the testbed's name (a scenario's ``testbed`` key).
        where: the testbed in messages (``"the taxi"``).
        declared: the testbed's controllers, one per dispatcher id.
        registered: undeclared ids build the registry's entry point here.
        method: what every controller here must have (``"decide"`` on the plant,
            ``"act"`` on the taxi and the trash task).

    Raises:
        TestbedError: an id declared twice.
    """

    def __init__(
        self,
        testbed: str,
        where: str,
        declared: Iterable[Controller] = (),
        *,
        registered: bool = False,
        method: str,
    ) -> None:
        self.testbed = testbed
        self.where = where
        self.registered = registered
        self.method = method
        by_id: dict[str, Controller] = {}
        for controller in declared:
            first = by_id.get(controller.dispatcher)
            if first is not None:
                raise TestbedError(
                    f"{where} declares dispatcher {controller.dispatcher!r} twice "
                    f"({first.entry_point} and {controller.entry_point}): one id, one controller"
                )
            by_id[controller.dispatcher] = controller
        self._declared = MappingProxyType(by_id)

    @property
    def declared(self) -> Mapping[str, Controller]:
        """The declared controllers by dispatcher id."""
        return self._declared

    def check(self, known: Collection[str]) -> None:
        """Every declared id is one of ``known`` (the registry's ids); ``TestbedError``
        naming the others otherwise. The runner checks it before it builds a controller."""
        unknown = sorted(set(self._declared) - set(known))
        if unknown:
            names = ", ".join(repr(name) for name in unknown)
            raise TestbedError(
                f"{self.where} declares controllers for dispatcher ids the registry does not "
                f"know: {names} (registered: {', '.join(sorted(known))})"
            )

    def entry(
        self,
        dispatcher_id: str,
        settings: Collection[str] = (),
        *,
        registered_entry: Callable[[], Callable[..., Any]] | None = None,
    ) -> tuple[Callable[..., Any], dict[str, Any]]:
        """The class or factory that builds ``dispatcher_id``'s controller here, and the
        kwargs that replace the registry's defaults.

        Args:
            dispatcher_id: the registered, versioned id.
            settings: the names of the user's settings: none may be a declared kwarg.
            registered_entry: loads the registry's entry point for the id; called only for
                an undeclared id on a testbed with ``registered=True``.

        Raises:
            TestbedError: the id does not run here, or a setting changes what it means here.
        """
        declared = self._declared.get(dispatcher_id)
        if declared is not None:
            fixed = sorted(set(settings) & set(declared.kwargs))
            if fixed:
                shown = ", ".join(f"{key} = {declared.kwargs[key]!r}" for key in fixed)
                raise TestbedError(
                    f"dispatcher {dispatcher_id!r} on {self.where} has {shown} by its "
                    "declaration: not a setting there"
                )
            return declared.load(), dict(declared.kwargs)
        if not self.registered:
            allowed = ", ".join(sorted(self._declared))
            raise TestbedError(
                f"dispatcher {dispatcher_id!r} does not run on {self.where} (allowed: {allowed})"
            )
        if registered_entry is None:
            raise ValueError(f"{self.where} builds {dispatcher_id!r} from the registry: none given")
        factory = registered_entry()
        owner = getattr(factory, "testbed", self.testbed)
        if owner != self.testbed:
            raise TestbedError(
                f"dispatcher {dispatcher_id!r} does not run on {self.where}; it is a "
                f"controller of testbed {owner!r}"
            )
        return factory, {}

    def build(
        self,
        dispatcher_id: str,
        settings: Mapping[str, Any] | None = None,
        *,
        defaults: Mapping[str, Any] | None = None,
        registered_entry: Callable[[], Callable[..., Any]] | None = None,
    ) -> Any:
        """The controller ``dispatcher_id`` names here, built with the registry's
        ``defaults`` (replaced by the declared kwargs) and the user's ``settings``.

        Raises:
            TestbedError: as :meth:`entry`, or the controller has no ``method``.
        """
        settings = dict(settings or {})
        factory, fixed = self.entry(
            dispatcher_id, tuple(settings), registered_entry=registered_entry
        )
        controller = factory(**{**(defaults or {}), **fixed, **settings})
        if not callable(getattr(controller, self.method, None)):
            raise TestbedError(
                f"dispatcher {dispatcher_id!r} does not run on {self.where}: "
                f"it has no {self.method}()"
            )
        return controller


class Testbed(Protocol):
    """A simulator the runner can drive. See ``docs/testbeds.md``.

    Attributes:
        name: the value of a scenario file's ``testbed`` key.
        horizon_unit: what ``--horizon`` counts (``"s"`` of simulated time, ``"steps"``).
        baselines: the non-learning dispatcher ids ``fms-bench evaluate`` compares frozen
            learners with by default (empty: the registry's industrial rules, the plant's).
        controllers: the registered dispatcher ids that run here and what each builds
            (:class:`Controllers`).

    Optional: ``default_horizon``; ``traces = True`` for a testbed whose ``simulate`` also
    takes ``trace_path`` (``fms-bench run --trace``; the runner passes it only then); and
    ``counts(scenario)``, the counts by name that ``fms-bench reproduce`` sets beside the
    paper's (its ``[[counts]]`` experiments).
    """

    name: str
    horizon_unit: str
    baselines: tuple[str, ...]
    controllers: Controllers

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
