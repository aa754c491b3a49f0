"""One registry of dispatchers, with versioned ids and lazy string entry points.

Modelled on Gymnasium's ``register(id=..., entry_point="pkg.module:Class", kwargs=...)`` and
``make()``: an id names a behaviour (``nsf-v0``); a change of behaviour gets a new version,
settings go in kwargs. Nothing is imported until ``make`` needs it. Third-party packages
register through the ``importlib.metadata`` entry-point group ``fms.dispatchers``::

    [project.entry-points."fms.dispatchers"]
    my-rule-v0 = "my_package.rules:MyRule"

The entry point's name is the dispatcher id; its value is a class or factory that takes the
kwargs and returns a ``Dispatcher``.
"""

from __future__ import annotations

import difflib
import importlib
import re
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from types import MappingProxyType
from typing import Any

from dispatchers.base import Dispatcher
from user_errors import UserError

ENTRY_POINT_GROUP = "fms.dispatchers"
"""The ``importlib.metadata`` entry-point group plugins register in."""

_ID = re.compile(r"^(?P<name>[a-z0-9][a-z0-9_.-]*?)-v(?P<version>\d+)$")


class UnknownDispatcherError(UserError, LookupError):
    """No dispatcher is registered under the name asked for, or its entry point cannot load."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class DispatcherSpec:
    """A registered dispatcher.

    Attributes:
        id: versioned id, ``<name>-v<version>``.
        entry_point: ``"module:attribute"`` of a class or factory returning a dispatcher.
        kwargs: default keyword arguments of the entry point.
        summary: one line for ``fms-bench list``.
        family: ``"rule"``, ``"learner"`` or ``"plugin"``.
        source: where it was registered from: ``"fms-bench"`` or the plugin's distribution.
    """

    id: str
    entry_point: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    summary: str = ""
    family: str = "rule"
    source: str = "fms-bench"

    @property
    def name(self) -> str:
        """The id without its version: ``nsf`` for ``nsf-v0``."""
        return _split(self.id)[0]

    @property
    def version(self) -> int:
        """The id's version number."""
        return _split(self.id)[1]

    def load(self) -> Callable[..., Dispatcher]:
        """Import the entry point (the first time) and return it."""
        module_name, _, attribute = self.entry_point.partition(":")
        try:
            module = importlib.import_module(module_name)
            target = module
            for part in attribute.split("."):
                target = getattr(target, part)
        except (ImportError, AttributeError) as error:
            raise UnknownDispatcherError(
                f"dispatcher {self.id!r}: cannot load entry point {self.entry_point!r} "
                f"(from {self.source}): {error}"
            ) from error
        except Exception as error:  # a plugin's module that raises while it is imported
            raise UnknownDispatcherError(
                f"dispatcher {self.id!r}: cannot load entry point {self.entry_point!r} "
                f"(from {self.source}): importing it raised {type(error).__name__}: {error}"
            ) from error
        if not callable(target):
            raise UnknownDispatcherError(
                f"dispatcher {self.id!r}: entry point {self.entry_point!r} is not callable"
            )
        return target


_registry: dict[str, DispatcherSpec] = {}
_plugins_loaded = False


def _split(dispatcher_id: str) -> tuple[str, int]:
    match = _ID.match(dispatcher_id)
    if match is None:
        raise ValueError(
            f"dispatcher id {dispatcher_id!r} is not of the form <name>-v<version>, "
            "lower case, e.g. 'nsf-v0'"
        )
    return match["name"], int(match["version"])


def register(
    id: str,
    entry_point: str,
    *,
    kwargs: Mapping[str, Any] | None = None,
    summary: str = "",
    family: str = "rule",
    source: str = "fms-bench",
) -> DispatcherSpec:
    """Register a dispatcher under a versioned id; registering an id twice is an error."""
    _split(id)
    if ":" not in entry_point:
        raise ValueError(f"entry point {entry_point!r} of {id!r} must be 'module:attribute'")
    if id in _registry:
        raise ValueError(f"dispatcher {id!r} is already registered (by {_registry[id].source})")
    spec = DispatcherSpec(
        id=id,
        entry_point=entry_point,
        kwargs=MappingProxyType(dict(kwargs or {})),
        summary=summary,
        family=family,
        source=source,
    )
    _registry[id] = spec
    return spec


def load_plugins() -> None:
    """Register every dispatcher that installed packages declare (once per process)."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if entry.name in _registry:
            continue  # a built-in id wins; a plugin cannot shadow it
        distribution = entry.dist.name if entry.dist is not None else "unknown package"
        try:
            register(
                entry.name,
                entry.value,
                summary=f"plugin from {distribution}",
                family="plugin",
                source=distribution,
            )
        except ValueError as error:
            # One broken plugin must not break make() for every other dispatcher.
            warnings.warn(
                f"ignoring dispatcher plugin {entry.name!r} from {distribution}: {error}",
                RuntimeWarning,
                stacklevel=2,
            )


def registered() -> list[DispatcherSpec]:
    """Every registered dispatcher, built-ins and plugins, sorted by id."""
    load_plugins()
    return [_registry[key] for key in sorted(_registry)]


def resolve(name: str) -> DispatcherSpec:
    """The spec for a versioned id, or for a bare name its highest version."""
    load_plugins()
    if name in _registry:
        return _registry[name]
    versions = [spec for spec in _registry.values() if spec.name == name]
    if versions:
        return max(versions, key=lambda spec: spec.version)
    names = sorted({spec.name for spec in _registry.values()} | set(_registry))
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    allowed = ", ".join(sorted({spec.name for spec in _registry.values()}))
    raise UnknownDispatcherError(f"unknown dispatcher {name!r}{hint} (allowed: {allowed})")


def make(name: str, **kwargs: Any) -> Dispatcher:
    """Build the dispatcher ``name`` (id or bare name), its kwargs overridden by ``kwargs``."""
    spec = resolve(name)
    factory = spec.load()
    return factory(**{**spec.kwargs, **kwargs})


_BUILT_IN = (
    ("fcfs-v0", "FirstComeFirstServe", "first come first serve: the oldest open request"),
    ("hqf-v0", "HighestQueueFirst", "highest queue first (MOQS): the longest pick-up queue"),
    ("nsf-v0", "NearestStationFirst", "nearest station first (STTF): the nearest pick-up"),
    ("mroqs-v0", "MinimumRemainingQueueSpace", "least room left in the pick-up queue"),
    ("random-v0", "RandomWorkCentre", "random work centre: a uniformly random open request"),
)
for _id, _class, _summary in _BUILT_IN:
    register(_id, f"dispatchers.rules:{_class}", summary=_summary, family="rule")

_LATER = (
    ("nv-v0", "NearestVehicleFirst", "nearest vehicle: a new request calls the nearest idle AGV"),
    ("sttf-reassign-v0", "ReassigningSTTF", "STTF; a new request may divert a nearer empty AGV"),
    ("mod-sttf-v0", "ModifiedSTTF", "Bozer & Yen's MOD STTF: reassignment both ways"),
    ("multi-attribute-v0", "MultiAttribute", "distance, buffer urgency and age, with reassignment"),
)
for _id, _class, _summary in _LATER:
    register(_id, f"dispatchers.modern:{_class}", summary=_summary, family="rule")

INDUSTRIAL_RULES = tuple(spec_id for spec_id, _, _ in (*_BUILT_IN, *_LATER))
"""Ids of the industrial rules, the CLI's default set."""

_LEARNERS = (
    ("single-hrl-v0", {"mode": "single"}, "one AGV learning the MAXQ hierarchy alone"),
    ("selfish-hrl-v0", {"mode": "selfish"}, "every AGV learns its own hierarchy, selfishly"),
    ("coop-hrl-v0", {"mode": "coop"}, "Cooperative HRL: joint values at Root"),
    ("coop-hrl-nav-v0", {"mode": "coop-nav"}, "Cooperative HRL: joint values at Root and Nav"),
)
for _id, _kwargs, _summary in _LEARNERS:
    register(
        _id,
        "learners.agv_dispatchers:HierarchicalLearner",
        kwargs=_kwargs,
        summary=_summary,
        family="learner",
    )
register(
    "flat-q-v0",
    "learners.agv_dispatchers:FlatQLearner",
    summary="one AGV, flat Q-learning over the whole state",
    family="learner",
)

LEARNERS = (*(spec_id for spec_id, _, _ in _LEARNERS), "flat-q-v0")
"""Ids of the paper's learners."""

register(
    "com-coop-hrl-v0",
    "learners.agv_dispatchers:HierarchicalLearner",
    kwargs={"mode": "com-coop"},
    summary="COM-Cooperative HRL: learns when to communicate, at comm_cost",
    family="learner",
)
register(
    "nearest-passenger-v0",
    "testbeds.taxi.rules:NearestPassenger",
    summary="taxi: nearest waiting passenger, with reservations",
    family="rule",
)
register(
    "nearest-can-v0",
    "testbeds.trash.rules:NearestCan",
    summary="trash: nearest unreserved can, shortest routes",
    family="rule",
)

register(
    "policy-v0",
    "dispatchers.policy:policy_dispatcher",
    summary="your policy over FleetDispatch-v0: policy = 'module:function' or model = 'sb3.zip'",
    family="plugin",
)
register(
    "ppo-v0",
    "learners.ppo:PPODispatcher",
    kwargs={"action_space": "request"},
    summary="MaskablePPO over FleetDispatch-v0's request slots (pip install '.[deep]')",
    family="learner",
)
register(
    "ppo-rule-v0",
    "learners.ppo:PPODispatcher",
    kwargs={"action_space": "rule"},
    summary="MaskablePPO choosing a rule per decision, the mixed rule (pip install '.[deep]')",
    family="learner",
)
DEEP_LEARNERS = ("ppo-v0", "ppo-rule-v0")
"""Ids of the deep-RL baselines (the ``deep`` extra trains them)."""
