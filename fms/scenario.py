"""Scenarios: every setting of one benchmark plant, as typed, frozen, validated data.

A :class:`Scenario` holds everything the simulation needs besides the layout itself: part
arrivals, machines and buffers, the AGV fleet and its action times, the reward and the
throughput metrics. Every field defaults to the paper's value (Ghavamzadeh, Mahadevan & Makar,
Section 4.2 and Table 1) or, where the paper is silent, to this project's documented choice
(``docs/model.md``, section 11), so ``Scenario()`` is the paper's plant.

Scenarios are written as TOML. A file may set any subset of keys; missing ones take their
defaults, or the values of the scenario it ``extends``::

    extends = "paper"          # optional: a built-in name, or a path relative to this file
    name = "paper-2agv"
    description = "The paper's plant with two AGVs."

    [agvs]
    count = 2
    start = ["x100y60", "x100y70"]

Tables merge key by key over the base; plain values replace. Unknown keys are rejected by their
dotted name with the closest allowed key suggested, types are checked (integers are accepted
where numbers are expected, booleans never where integers are), and every constraint is checked
whether a scenario comes from a file, a dict or a direct constructor call. Errors are
:class:`ScenarioError` (a ``ValueError``) naming the file and the dotted key.

The built-in scenarios live in ``fms/data/scenarios/*.toml``; :func:`builtin_scenarios` lists
them and :func:`load_scenario` loads one by name or any scenario file by path.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import os
import tomllib
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, ClassVar

import tomli_w

from fms.layout import Layout
from user_errors import UserError

__all__ = [
    "AgvConfig",
    "ArrivalConfig",
    "BreakdownConfig",
    "DemandPhase",
    "MachineConfig",
    "MetricsConfig",
    "RewardConfig",
    "Scenario",
    "ScenarioError",
    "builtin_scenarios",
    "check_layout",
    "load_scenario",
    "replace_in",
    "scenario_from_dict",
    "scenario_to_dict",
    "scenario_to_toml",
    "suite_scenarios",
]

SCORES = ("throughput", "flow_time")
"""The allowed values of ``metrics.score`` (see :class:`MetricsConfig`)."""

PART_MIX_TOLERANCE = 1e-9
"""How far ``arrivals.part_mix`` may sum away from 1."""

_EXTENDS = "extends"
_MAX_EXTENDS_DEPTH = 16


class ScenarioError(UserError, ValueError):
    """A scenario that cannot be read or breaks a rule.

    The message names the source (file path, ``<dict>``, ...) when there is one, then the dotted
    key, then the rule, e.g. ``paper.toml: arrivals.part_mix must sum to 1 (got 0.95)``.

    Attributes:
        message: the message without the source prefix.
        key: the dotted key at fault (``"agvs.count"``), or None when no single key is.
        source: where the scenario came from, or None.
    """

    def __init__(self, message: str, *, key: str | None = None, source: str | None = None):
        self.message = message
        self.key = key
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)

    def with_source(self, source: str) -> ScenarioError:
        """Return this error with ``source`` as its source, unless it already names one."""
        if self.source is not None:
            return self
        return ScenarioError(self.message, key=self.key, source=source)


# --------------------------------------------------------------------------- validation helpers


def _describe(value: object) -> str:
    return f"{type(value).__name__} {value!r}"


def _type_name(tp: object) -> str:
    if tp is bool:
        return "a boolean (true or false)"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if typing.get_origin(tp) is tuple:
        item = typing.get_args(tp)[0]
        return {float: "an array of numbers", str: "an array of strings"}.get(item, "an array")
    return "a table"


def _coerce(value: object, tp: object, key: str) -> object:
    """Check ``value`` against the field type ``tp``; return it in canonical form.

    Canonical forms: numbers where floats are expected become ``float``; integral numbers where
    ints are expected become ``int``; lists become tuples. Booleans are never numbers.
    """
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
    elif tp is float:
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    elif typing.get_origin(tp) is tuple:
        if isinstance(value, list | tuple):
            item = typing.get_args(tp)[0]
            return tuple(_coerce(v, item, f"{key}[{i}]") for i, v in enumerate(value))
    elif isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if isinstance(value, Mapping):
            allowed = _field_names(tp)
            for sub in value:
                if sub not in allowed:
                    raise _unknown_key(f"{key}.{sub}", str(sub), allowed)
            try:
                return tp(**value)
            except TypeError as err:  # a required key is missing
                raise ScenarioError(f"{key}: {err}", key=key) from None
    elif isinstance(tp, type):
        if isinstance(value, tp):
            return value
    else:  # pragma: no cover - a field type this module does not know
        raise TypeError(f"{key}: unsupported field type {tp!r}")
    raise ScenarioError(f"{key} must be {_type_name(tp)} (got {_describe(value)})", key=key)


_FIELD_TYPES: dict[type, dict[str, Any]] = {}
"""Resolved field annotations per config class, filled on first use."""


def _field_types(cls: type) -> dict[str, Any]:
    if cls not in _FIELD_TYPES:
        _FIELD_TYPES[cls] = typing.get_type_hints(cls)
    return _FIELD_TYPES[cls]


def _normalize(obj: object, section: str) -> None:
    """Type-check every field of the frozen dataclass ``obj`` and store canonical values."""
    types = _field_types(type(obj))
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        new = _coerce(value, types[f.name], f"{section}.{f.name}" if section else f.name)
        if new is not value:
            object.__setattr__(obj, f.name, new)


def _key(section: str, name: str) -> str:
    return f"{section}.{name}" if section else name


def _fmt(x: float) -> str:
    return f"{x:g}"


def _positive(section: str, name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        key = _key(section, name)
        raise ScenarioError(f"{key} must be a finite time > 0 (got {_fmt(value)})", key=key)


def _non_negative(section: str, name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        key = _key(section, name)
        raise ScenarioError(f"{key} must be a finite number >= 0 (got {_fmt(value)})", key=key)


def _finite(section: str, name: str, value: float) -> None:
    if not math.isfinite(value):
        key = _key(section, name)
        raise ScenarioError(f"{key} must be a finite number (got {_fmt(value)})", key=key)


def _at_least_one(section: str, name: str, value: int) -> None:
    if value < 1:
        key = _key(section, name)
        raise ScenarioError(f"{key} must be an integer >= 1 (got {value})", key=key)


def _non_empty_tuple(section: str, name: str, value: tuple[object, ...]) -> None:
    if not value:
        key = _key(section, name)
        raise ScenarioError(f"{key} must list at least one value (got [])", key=key)


# --------------------------------------------------------------------------- the dataclasses


@dataclass(frozen=True, kw_only=True, slots=True)
class DemandPhase:
    """One phase of a changing demand (an entry of ``arrivals.schedule``, docs/model.md §3.4).

    From ``from_s`` until the next phase starts, parts arrive with this mean inter-arrival
    time and part mix; before the first phase, the ``[arrivals]`` values hold.
    """

    SECTION: ClassVar[str] = "arrivals.schedule"

    from_s: float
    """When the phase starts, simulated seconds (> 0; phases in increasing order)."""

    interarrival_mean_s: float
    """Mean inter-arrival time in this phase, seconds (> 0). The draw is the ``[arrivals]``
    uniform draw scaled by this mean over ``arrivals.interarrival_mean_s``, so the phases of
    two runs of one seed see the same draws, stretched or squeezed."""

    part_mix: tuple[float, ...] = ()
    """Part mix in this phase (as ``arrivals.part_mix``); empty: the ``[arrivals]`` mix."""

    def __post_init__(self) -> None:
        s = self.SECTION
        _normalize(self, s)
        _positive(s, "from_s", self.from_s)
        _positive(s, "interarrival_mean_s", self.interarrival_mean_s)
        if self.part_mix:
            key = _key(s, "part_mix")
            if any(not (math.isfinite(p) and p >= 0) for p in self.part_mix):
                raise ScenarioError(f"{key} entries must be probabilities >= 0", key=key)
            total = math.fsum(self.part_mix)
            if abs(total - 1.0) > PART_MIX_TOLERANCE:
                raise ScenarioError(f"{key} must sum to 1 (got {total:.12g})", key=key)


@dataclass(frozen=True, kw_only=True, slots=True)
class ArrivalConfig:
    """Raw parts arriving at the warehouse (TOML table ``[arrivals]``)."""

    SECTION: ClassVar[str] = "arrivals"

    interarrival_mean_s: float = 4.0
    """Mean of the uniform inter-arrival time of parts, in seconds (Table 1: 4 s)."""

    interarrival_variance_s2: float = 1.0
    """Variance of the inter-arrival time, in s^2 (Table 1: 1). The time is
    Uniform(mean - sqrt(3 v), mean + sqrt(3 v)); the lower bound must stay above 0."""

    part_mix: tuple[float, ...] = (0.20, 0.28, 0.22, 0.30)
    """Probability that an arriving part is of type 1..n (Table 1: 0.20, 0.28, 0.22, 0.30).
    Each >= 0, summing to 1; its length is the number of part types (and machines)."""

    warehouse_capacity: float = math.inf
    """Parts of each type the warehouse holds (a FIFO queue per type); ``inf`` (TOML ``inf``)
    means unbounded, the default (docs/model.md §3.1: "we decide"). Otherwise an integer >= 1,
    stored as ``int``; parts arriving at a full queue are turned away."""

    schedule: tuple[DemandPhase, ...] = ()
    """Changing demand: phases that change the mean inter-arrival time and the part mix
    over the run (docs/model.md §3.4), as an array of tables ``[[arrivals.schedule]]`` with
    ``from_s``, ``interarrival_mean_s`` and optionally ``part_mix``. Empty (the default):
    demand does not change."""

    def __post_init__(self) -> None:
        s = self.SECTION
        _normalize(self, s)
        _positive(s, "interarrival_mean_s", self.interarrival_mean_s)
        key = _key(s, "schedule")
        for i, phase in enumerate(self.schedule):
            if i and phase.from_s <= self.schedule[i - 1].from_s:
                raise ScenarioError(
                    f"{key}[{i}].from_s must be after the phase before it "
                    f"({_fmt(phase.from_s)} <= {_fmt(self.schedule[i - 1].from_s)})",
                    key=key,
                )
            if phase.part_mix and len(phase.part_mix) != len(self.part_mix):
                raise ScenarioError(
                    f"{key}[{i}].part_mix must have one entry per part type: "
                    f"{len(self.part_mix)} (got {len(phase.part_mix)})",
                    key=key,
                )
        _non_negative(s, "interarrival_variance_s2", self.interarrival_variance_s2)
        low, _ = self.interarrival_bounds
        if not low > 0:
            key = _key(s, "interarrival_variance_s2")
            raise ScenarioError(
                f"{key} is too large: the inter-arrival time is Uniform(mean - sqrt(3 v), "
                f"mean + sqrt(3 v)) and its lower bound must be > 0 (got mean "
                f"{_fmt(self.interarrival_mean_s)}, v {_fmt(self.interarrival_variance_s2)}, "
                f"lower bound {low:.6g}); v must be < mean^2 / 3",
                key=key,
            )
        key = _key(s, "part_mix")
        _non_empty_tuple(s, "part_mix", self.part_mix)
        for i, p in enumerate(self.part_mix):
            if not (math.isfinite(p) and p >= 0):
                raise ScenarioError(
                    f"{key}[{i}] must be a probability >= 0 (got {_fmt(p)})", key=key
                )
        total = math.fsum(self.part_mix)
        if abs(total - 1.0) > PART_MIX_TOLERANCE:
            raise ScenarioError(f"{key} must sum to 1 (got {total:.12g})", key=key)
        cap = self.warehouse_capacity
        if cap != math.inf:
            key = _key(s, "warehouse_capacity")
            if not (math.isfinite(cap) and cap >= 1 and float(cap).is_integer()):
                raise ScenarioError(
                    f"{key} must be inf (unbounded) or an integer >= 1 (got {_fmt(cap)})", key=key
                )
            object.__setattr__(self, "warehouse_capacity", int(cap))

    @property
    def interarrival_bounds(self) -> tuple[float, float]:
        """The (low, high) bounds of the uniform inter-arrival time, in seconds."""
        half = math.sqrt(3.0 * self.interarrival_variance_s2)
        return (self.interarrival_mean_s - half, self.interarrival_mean_s + half)


@dataclass(frozen=True, kw_only=True, slots=True)
class MachineConfig:
    """The machines M1..Mn and their buffers (TOML table ``[machines]``)."""

    SECTION: ClassVar[str] = "machines"

    assembly_mean_s: tuple[float, ...] = (15.0, 24.0, 24.0, 30.0)
    """Mean assembly time of machine i (part type i), in seconds (Table 1: 15, 24, 24, 30).
    One entry per part type; each > 0."""

    assembly_sd_s: float = 2.0
    """Standard deviation of the normal assembly time, in seconds (Table 1 gives 2 s as a
    "variance"; docs/model.md §3.3 decides to use it as the sd). Draws are truncated below at
    ``agvs.min_duration_s``."""

    input_capacity: int = 3
    """Slots of each drop-off station Di, the machine's input buffer (the paper: 3). >= 1."""

    output_capacity: int = 3
    """Slots of each pick-up station Pi, the machine's output buffer (the paper: 3). >= 1.
    A machine whose Pi is full holds its finished assembly and is blocked."""

    def __post_init__(self) -> None:
        s = self.SECTION
        _normalize(self, s)
        _non_empty_tuple(s, "assembly_mean_s", self.assembly_mean_s)
        for i, t in enumerate(self.assembly_mean_s):
            _positive(s, f"assembly_mean_s[{i}]", t)
        _non_negative(s, "assembly_sd_s", self.assembly_sd_s)
        _at_least_one(s, "input_capacity", self.input_capacity)
        _at_least_one(s, "output_capacity", self.output_capacity)


@dataclass(frozen=True, kw_only=True, slots=True)
class AgvConfig:
    """The AGV fleet and its action times (TOML table ``[agvs]``)."""

    SECTION: ClassVar[str] = "agvs"

    count: int = 4
    """Number of AGVs (the paper's multi-agent experiments: 4). >= 1."""

    start: tuple[str, ...] = ("x100y60", "x100y70", "x100y80", "x100y90")
    """Layout node id where each AGV starts, one per AGV (``len == count``); checked against
    the layout by :func:`check_layout`. An empty tuple means the default: the AGVs wait on
    the path from the Unload point to the Load point, one per location, starting at the
    location before Load and going back (so they work with any layout). A file that names
    another layout than its base and sets no ``start`` gets this default, not the base's."""

    primitive_mean_s: float = 0.001
    """Mean duration of left, forward, right, load and unload, in seconds (Table 1: 0.001;
    the paper's Figure 7 uses 2)."""

    primitive_sd_s: float = 0.00005
    """Standard deviation of the primitive duration, in seconds (Table 1's "variance" 0.00005,
    used as the sd)."""

    idle_mean_s: float = 1.0
    """Mean duration of the idle action, in seconds (Table 1: 1)."""

    idle_sd_s: float = 0.1
    """Standard deviation of the idle duration, in seconds (Table 1: 0.1, used as the sd)."""

    min_duration_s: float = 1e-6
    """Every normal duration (actions and assembly) is truncated below at this positive time,
    in seconds (docs/model.md §3.3: "we decide")."""

    speed_m_s: float = 0.0
    """Travel speed in layout units (metres) per second. 0, the default and the paper's
    model: every move takes one primitive duration whatever the edge's length. > 0: a move
    along an edge of length L takes L / speed_m_s on average, with the primitive spread
    ``primitive_sd_s`` (docs/model.md §4.6)."""

    handling_mean_s: float = 0.0
    """Mean duration of load and unload, in seconds. 0, the default: the primitive mean
    ``primitive_mean_s`` (the paper's model). > 0: this mean, with the primitive spread
    (docs/model.md §4.6)."""

    zone_control: bool = False
    """If true, an AGV may not enter a location another AGV occupies and waits instead. Off by
    default: the paper does not model it (docs/model.md §4.5: "we decide")."""

    def __post_init__(self) -> None:
        s = self.SECTION
        _normalize(self, s)
        _at_least_one(s, "count", self.count)
        if self.start:
            key = _key(s, "start")
            if len(self.start) != self.count:
                raise ScenarioError(
                    f"{key} must list one node per AGV: {self.count} for agvs.count = "
                    f"{self.count}, or [] for the default (got {len(self.start)})",
                    key=key,
                )
            for i, node in enumerate(self.start):
                if not node:
                    raise ScenarioError(f"{key}[{i}] must be a non-empty node id", key=key)
            if self.zone_control:
                seen: set[str] = set()
                for node in self.start:
                    if node in seen:
                        raise ScenarioError(
                            f"{key} puts two AGVs on node {node!r}, but agvs.zone_control is "
                            "on: AGVs may not share a location",
                            key=key,
                        )
                    seen.add(node)
        _positive(s, "primitive_mean_s", self.primitive_mean_s)
        _non_negative(s, "primitive_sd_s", self.primitive_sd_s)
        _positive(s, "idle_mean_s", self.idle_mean_s)
        _non_negative(s, "idle_sd_s", self.idle_sd_s)
        _positive(s, "min_duration_s", self.min_duration_s)
        _non_negative(s, "speed_m_s", self.speed_m_s)
        _non_negative(s, "handling_mean_s", self.handling_mean_s)

    @property
    def load_unload_mean_s(self) -> float:
        """The mean duration of load and unload: ``handling_mean_s``, or the primitive mean
        when that is 0."""
        return self.handling_mean_s or self.primitive_mean_s


@dataclass(frozen=True, kw_only=True, slots=True)
class BreakdownConfig:
    """Machines and AGVs that fail and are repaired (TOML table ``[breakdowns]``).

    Off by default (the paper has no failures). Both wear out only while they work: a
    machine's time between failures counts its assembly time, an AGV's its travel and
    load/unload time; both times between failures and repair times are exponential
    (docs/model.md §4.7). Failures draw from streams of their own, so turning them on leaves
    the arrivals, part types and assembly times of a seed unchanged.
    """

    SECTION: ClassVar[str] = "breakdowns"

    machine_mtbf_s: float = math.inf
    """Mean assembly time between two failures of a machine, seconds; ``inf``: never fails."""

    machine_repair_mean_s: float = 300.0
    """Mean repair time of a machine, seconds (> 0). A failure pauses the assembly in
    progress, which resumes where it stopped once repaired."""

    agv_mtbf_s: float = math.inf
    """Mean working time (travel, load and unload) between two failures of an AGV, seconds;
    ``inf``: never fails."""

    agv_repair_mean_s: float = 300.0
    """Mean repair time of an AGV, seconds (> 0). A failing AGV finishes its current action,
    then stands where it is with its load and its claims until repaired."""

    def __post_init__(self) -> None:
        s = self.SECTION
        _normalize(self, s)
        for name in ("machine_mtbf_s", "agv_mtbf_s"):
            value = getattr(self, name)
            if not value > 0:
                key = _key(s, name)
                raise ScenarioError(
                    f"{key} must be a time > 0, or inf for no failures (got {_fmt(value)})",
                    key=key,
                )
        _positive(s, "machine_repair_mean_s", self.machine_repair_mean_s)
        _positive(s, "agv_repair_mean_s", self.agv_repair_mean_s)

    @property
    def machines_fail(self) -> bool:
        """Whether machines fail at all."""
        return self.machine_mtbf_s != math.inf

    @property
    def agvs_fail(self) -> bool:
        """Whether AGVs fail at all."""
        return self.agv_mtbf_s != math.inf


@dataclass(frozen=True, kw_only=True, slots=True)
class RewardConfig:
    """Reward per primitive action, for learners (TOML table ``[reward]``).

    The paper does not state the AGV reward; docs/model.md §5.3 decides, after the author's
    thesis for the single-AGV version of the domain. Throughput, not reward, is what the
    benchmark reports.
    """

    SECTION: ClassVar[str] = "reward"

    success: float = 20.0
    """Reward for each successful load, put, pick or unload."""

    failure: float = -5.0
    """Reward for each failed (illegal) load, put, pick or unload."""

    step: float = -1.0
    """Reward for every other primitive action (left, forward, right, idle)."""

    def __post_init__(self) -> None:
        s = self.SECTION
        _normalize(self, s)
        _finite(s, "success", self.success)
        _finite(s, "failure", self.failure)
        _finite(s, "step", self.step)


@dataclass(frozen=True, kw_only=True, slots=True)
class MetricsConfig:
    """How throughput is measured (TOML table ``[metrics]``)."""

    SECTION: ClassVar[str] = "metrics"

    warmup_s: float = 1000.0
    """The mean throughput counts only assemblies unloaded after this simulated time, in
    seconds. >= 0."""

    window_s: float = 600.0
    """Width of one window of the throughput time series, in seconds. > 0."""

    score: str = "throughput"
    """What ranks dispatchers on this scenario (docs/model.md §7.2): ``"throughput"`` (the
    credited throughput per minute, higher is better; for an overloaded plant) or
    ``"flow_time"`` (the mean flow time by Little's law in seconds, lower is better; for a
    plant below saturation, where every sane dispatcher delivers what arrives)."""

    def __post_init__(self) -> None:
        s = self.SECTION
        _normalize(self, s)
        _non_negative(s, "warmup_s", self.warmup_s)
        _positive(s, "window_s", self.window_s)
        if self.score not in SCORES:
            key = _key(s, "score")
            raise ScenarioError(
                f"{key} must be one of {', '.join(map(repr, SCORES))} (got {self.score!r})",
                key=key,
            )


@dataclass(frozen=True, kw_only=True, slots=True)
class Scenario:
    """Every setting of one benchmark plant except the layout's geometry.

    ``Scenario()`` is the paper's plant (Table 1, four AGVs, fast primitives). Load variants
    with :func:`load_scenario` and derive them with :func:`replace_in`.
    """

    name: str = "paper"
    """Short name of the scenario, used in run directories and reports."""

    description: str = ""
    """Free text: what the scenario is for, and its source."""

    suite: bool = False
    """Whether the scenario belongs to the benchmark suite (:func:`suite_scenarios`), the
    scenarios every dispatcher is ranked on (docs/model.md §10)."""

    layout: str = "paper"
    """A built-in layout name, or a path to a layout TOML file. When a scenario is loaded from
    a file, a relative path is resolved against that file's folder (and stored absolute)."""

    arrivals: ArrivalConfig = field(default_factory=ArrivalConfig)
    """Part arrivals at the warehouse."""

    machines: MachineConfig = field(default_factory=MachineConfig)
    """Machines and their input and output buffers."""

    agvs: AgvConfig = field(default_factory=AgvConfig)
    """The AGV fleet and its action times."""

    breakdowns: BreakdownConfig = field(default_factory=BreakdownConfig)
    """Failures and repairs of machines and AGVs (off by default)."""

    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward per primitive action, for learners."""

    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    """How throughput is measured."""

    def __post_init__(self) -> None:
        _normalize(self, "")
        if not self.name:
            raise ScenarioError("name must be a non-empty string", key="name")
        if not self.layout:
            raise ScenarioError("layout must be a layout name or a path (got '')", key="layout")
        n_mix, n_machines = len(self.arrivals.part_mix), len(self.machines.assembly_mean_s)
        if n_mix != n_machines:
            raise ScenarioError(
                f"machines.assembly_mean_s must have one entry per part type: "
                f"{n_mix} for arrivals.part_mix (got {n_machines})",
                key="machines.assembly_mean_s",
            )

    @property
    def n_types(self) -> int:
        """Number of part types, which is also the number of machines."""
        return len(self.arrivals.part_mix)


_SECTIONS: dict[str, type] = {
    "arrivals": ArrivalConfig,
    "machines": MachineConfig,
    "agvs": AgvConfig,
    "breakdowns": BreakdownConfig,
    "reward": RewardConfig,
    "metrics": MetricsConfig,
}
"""Top-level TOML tables and the dataclass each one builds."""


def _field_names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


# --------------------------------------------------------------------------- unknown keys


def _unknown_key(key: str, name: str, allowed: list[str]) -> ScenarioError:
    close = difflib.get_close_matches(name, allowed, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ";"
    return ScenarioError(f"{key}: unknown key{hint} allowed: {', '.join(allowed)}", key=key)


def _check_keys(data: Mapping[Any, Any], *, allow_extends: bool) -> None:
    """Reject keys that are not scenario fields, at the top level and inside each table."""
    top = _field_names(Scenario) + ([_EXTENDS] if allow_extends else [])
    for name, value in data.items():
        if name not in top:
            raise _unknown_key(str(name), str(name), top)
        if name in _SECTIONS and isinstance(value, Mapping):
            allowed = _field_names(_SECTIONS[name])
            for sub in value:
                if sub not in allowed:
                    raise _unknown_key(f"{name}.{sub}", str(sub), allowed)


# --------------------------------------------------------------------------- files and extends


def _scenario_dir() -> Traversable:
    return resources.files("fms.data") / "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios (``fms/data/scenarios/*.toml``), sorted."""
    return sorted(
        entry.name.removesuffix(".toml")
        for entry in _scenario_dir().iterdir()
        if entry.name.endswith(".toml") and entry.is_file()
    )


def suite_scenarios() -> list[str]:
    """Names of the built-in scenarios that belong to the benchmark suite (``suite = true``),
    sorted."""
    return [name for name in builtin_scenarios() if load_scenario(name).suite]


def _unknown_builtin(name: str, *, key: str | None = None) -> ScenarioError:
    names = builtin_scenarios()
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ";"
    where = f"{key}: " if key else ""
    return ScenarioError(
        f"{where}unknown built-in scenario {name!r}{hint} built-ins: {', '.join(names)} "
        "(or give a path to a .toml file)",
        key=key,
    )


def _looks_like_path(text: str) -> bool:
    return text.endswith(".toml") or "/" in text or os.sep in text


def _read_toml(resource: Traversable, label: str) -> dict[str, Any]:
    try:
        raw = resource.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"scenario file not found: {label}") from None
    except OSError as err:
        raise ScenarioError(f"cannot read scenario file {label}: {err}") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise ScenarioError(f"invalid TOML (not UTF-8): {err}", source=label) from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"invalid TOML: {err}", source=label) from None


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Merge ``over`` onto ``base`` one level deep: tables merge key by key, values replace."""
    merged = dict(base)
    for name, value in over.items():
        old = merged.get(name)
        if isinstance(old, Mapping) and isinstance(value, Mapping):
            merged[name] = {**old, **value}
        else:
            merged[name] = value
    return merged


def _expand(
    data: Mapping[str, Any],
    *,
    source: str,
    base_dir: Path | None,
    chain: tuple[str, ...],
    from_file: bool = True,
    origins: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Check ``data``'s keys and resolve its ``extends`` chain; return plain merged data.

    An ``agvs.start`` belongs to the layout it was written for: when ``data`` names another
    layout than its base (the built-in defaults' ``"paper"`` without ``extends``) and sets no
    ``agvs.start`` of its own, the AGVs start at the new layout's default places (``[]``).

    Args:
        data: one scenario's raw key/value data.
        source: where ``data`` came from, for error messages and cycle detection.
        base_dir: folder that a relative ``extends`` path (and, from a file, a relative
            ``layout`` path) resolves against; None if there is none.
        chain: sources already being expanded (the files that extend this one).
        from_file: whether ``data`` was read from a file; only then is ``layout`` resolved.
        origins: filled with the source that last set each of ``_TRACKED`` keys, so an error
            can say where a value the user never wrote came from.
    """
    try:
        _check_keys(data, allow_extends=True)
    except ScenarioError as err:
        raise err.with_source(source) from None
    own = dict(data)
    layout = own.get("layout")
    if from_file and isinstance(layout, str) and _looks_like_path(layout) and base_dir:
        own["layout"] = str((base_dir / layout).resolve())
    if _EXTENDS not in own:
        _note_origins(own, source, origins)
        return _drop_foreign_starts(own, own, base_layout=_DEFAULT_LAYOUT)
    target = own.pop(_EXTENDS)
    if not isinstance(target, str):
        raise ScenarioError(
            f"extends must be a built-in scenario name or a path (got {_describe(target)})",
            key=_EXTENDS,
            source=source,
        )
    if len(chain) >= _MAX_EXTENDS_DEPTH:
        raise ScenarioError(
            f"extends chain is too deep: {' -> '.join((*chain, source))}",
            key=_EXTENDS,
            source=source,
        )
    if _looks_like_path(target):
        path = Path(target)
        if not path.is_absolute():
            if base_dir is None:
                raise ScenarioError(
                    f"extends: relative path {target!r} has no folder to resolve against; "
                    "use an absolute path",
                    key=_EXTENDS,
                    source=source,
                )
            path = base_dir / path
        base = _load_raw_file(path, chain=(*chain, source), origins=origins)
    else:
        if target not in builtin_scenarios():
            raise _unknown_builtin(target, key=_EXTENDS).with_source(source)
        base = _load_raw_builtin(target, chain=(*chain, source), origins=origins)
    _note_origins(own, source, origins)
    base_layout = base.get("layout", _DEFAULT_LAYOUT)
    return _drop_foreign_starts(_merge(base, own), own, base_layout=base_layout)


_TRACKED = ("layout", "agvs.start", "agvs.count")
"""Keys whose origin (the file that set them) errors report when the user did not write them."""

_DEFAULT_LAYOUT = "paper"
"""The layout of the built-in defaults (``Scenario().layout``), whose starts they are."""


def _note_origins(own: Mapping[str, Any], source: str, origins: dict[str, str] | None) -> None:
    if origins is None:
        return
    for dotted in _TRACKED:
        head, _, tail = dotted.partition(".")
        table = own.get(head)
        if (not tail and head in own) or (tail and isinstance(table, Mapping) and tail in table):
            origins[dotted] = source


def _drop_foreign_starts(
    merged: dict[str, Any], own: Mapping[str, Any], *, base_layout: object
) -> dict[str, Any]:
    """``merged`` with ``agvs.start = []`` if ``own`` changes the layout but not the starts.

    Start nodes name nodes of the layout they were written for (see ``_expand``). Values of
    the wrong type are left alone, for ``_build`` to report.
    """
    own_agvs = own.get("agvs", {})
    merged_agvs = merged.get("agvs", {})
    if (
        "layout" not in own
        or own["layout"] == base_layout
        or not isinstance(own_agvs, Mapping)
        or "start" in own_agvs
        or not isinstance(merged_agvs, Mapping)
    ):
        return merged
    merged["agvs"] = {**merged_agvs, "start": []}
    return merged


def _cycle(chain: tuple[str, ...], label: str) -> ScenarioError:
    return ScenarioError(
        f"extends cycle: {' -> '.join((*chain, label))}",
        key=_EXTENDS,
        source=chain[-1] if chain else None,
    )


def _builtin_resource(name: str) -> Traversable:
    return _scenario_dir() / f"{name}.toml"


def _load_raw_builtin(
    name: str, *, chain: tuple[str, ...], origins: dict[str, str] | None = None
) -> dict[str, Any]:
    resource = _builtin_resource(name)
    label = str(resource)
    if label in chain:
        raise _cycle(chain, label)
    base_dir = Path(label).parent if isinstance(resource, Path) else None
    data = _read_toml(resource, label)
    return _expand(data, source=label, base_dir=base_dir, chain=chain, origins=origins)


def _load_raw_file(
    path: Path, *, chain: tuple[str, ...], origins: dict[str, str] | None = None
) -> dict[str, Any]:
    label = os.fspath(path)
    if label in chain or path.resolve() in {Path(c).resolve() for c in chain}:
        raise _cycle(chain, label)
    data = _read_toml(path, label)
    return _expand(data, source=label, base_dir=path.resolve().parent, chain=chain, origins=origins)


def _inherited(err: ScenarioError, source: str, origins: Mapping[str, str] | None) -> ScenarioError:
    """``err`` saying where its key's value came from, when ``source`` did not write it."""
    if origins is None or err.key not in _TRACKED or origins.get(err.key) == source:
        return err
    origin = origins.get(err.key)
    came = f"from {origin}" if origin else "from the built-in defaults (the paper's plant)"
    return ScenarioError(
        f"{err.message}; {err.key} is not set in this scenario: its value comes {came}",
        key=err.key,
        source=err.source,
    )


def _build(
    data: Mapping[str, Any], *, source: str, origins: Mapping[str, str] | None = None
) -> Scenario:
    """Build a validated Scenario from merged data without ``extends``."""
    try:
        _check_keys(data, allow_extends=False)
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            if name in _SECTIONS:
                if not isinstance(value, Mapping):
                    raise ScenarioError(
                        f"{name} must be a table (got {_describe(value)})", key=str(name)
                    )
                value = _SECTIONS[name](**value)
            kwargs[name] = value
        return Scenario(**kwargs)
    except ScenarioError as err:
        raise _inherited(err, source, origins).with_source(source) from None


# --------------------------------------------------------------------------- public functions


def load_scenario(source: str | os.PathLike[str]) -> Scenario:
    """Load a built-in scenario by name, or a scenario TOML file by path.

    A string is taken as a path if it names an existing file, ends with ``.toml`` or contains
    a path separator; otherwise it must be a built-in name (see :func:`builtin_scenarios`).

    Args:
        source: a built-in scenario name such as ``"paper"``, or a path to a ``.toml`` file.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: if the name is unknown (the closest built-in is suggested), the file is
            missing or is not valid TOML, or any key or value breaks a rule.
    """
    if isinstance(source, str) and not (_looks_like_path(source) or Path(source).is_file()):
        if source not in builtin_scenarios():
            raise _unknown_builtin(source)
        label = str(_builtin_resource(source))
        return _build(_load_raw_builtin(source, chain=()), source=label)
    path = Path(source)
    origins: dict[str, str] = {}
    raw = _load_raw_file(path, chain=(), origins=origins)
    return _build(raw, source=os.fspath(path), origins=origins)


def check_layout(scenario: Scenario, layout: Layout, *, source: str | None = None) -> None:
    """Check that ``scenario`` fits ``layout``, the layout its ``layout`` key names.

    A scenario is valid on its own (see :class:`Scenario`); these rules need the layout too:
    one part type per machine, every ``agvs.start`` node in the layout, and room for the
    default starts (one AGV per location). Everything that puts a scenario on a layout calls
    it: ``fms.plant.Plant``, the command line before any run, the RL environments.

    Args:
        scenario: the scenario.
        layout: its layout, loaded.
        source: where the scenario came from (its file), for the message.

    Raises:
        ScenarioError: naming the key at fault and the layout.
    """
    problem = _misfit(scenario, layout)
    if problem is not None:
        raise problem if source is None else problem.with_source(source)


def _misfit(scenario: Scenario, layout: Layout) -> ScenarioError | None:
    """The first rule of :func:`check_layout` that ``scenario`` breaks on ``layout``."""
    where = f"layout {layout.name!r} ({layout.source})"
    n = layout.n_types
    if scenario.n_types != n:
        return ScenarioError(
            f"arrivals.part_mix has {scenario.n_types} part types but {where} has {n} "
            f"machines (stations D1..D{n}, P1..P{n}): give arrivals.part_mix and "
            "machines.assembly_mean_s one entry per machine",
            key="arrivals.part_mix",
        )
    agvs = scenario.agvs
    nodes = layout.node_ids
    known = set(nodes)
    for i, node in enumerate(agvs.start):
        if node not in known:
            close = difflib.get_close_matches(node, nodes, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            return ScenarioError(
                f"agvs.start[{i}] is {node!r}, which is not a node of {where}{hint}",
                key="agvs.start",
            )
    if not agvs.start and agvs.count > len(nodes):
        return ScenarioError(
            f"agvs.count = {agvs.count} AGVs do not fit on the {len(nodes)} locations of "
            f"{where}: the default starts (agvs.start = []) put one AGV per location; use at "
            f"most {len(nodes)} AGVs or list agvs.start",
            key="agvs.count",
        )
    return None


def scenario_from_dict(data: Mapping[str, Any], *, source: str = "<dict>") -> Scenario:
    """Build a scenario from TOML-shaped data (top-level keys, one mapping per table).

    The rules are those of a scenario file: missing keys take defaults, ``extends`` may name a
    built-in scenario (or a path, relative to the working directory), unknown keys and wrong
    types are rejected.

    Args:
        data: the scenario's keys and tables, e.g. ``{"agvs": {"count": 2, ...}}``.
        source: how error messages name where ``data`` came from.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: if any key or value breaks a rule.
    """
    if not isinstance(data, Mapping):
        raise ScenarioError(f"a scenario must be a table (got {_describe(data)})", source=source)
    origins: dict[str, str] = {}
    merged = _expand(
        data, source=source, base_dir=Path.cwd(), chain=(), from_file=False, origins=origins
    )
    return _build(merged, source=source, origins=origins)


def _config_to_dict(config: object) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):  # type: ignore[arg-type]
        value = getattr(config, f.name)
        if isinstance(value, tuple):
            value = [_config_to_dict(v) if dataclasses.is_dataclass(v) else v for v in value]
        out[f.name] = value
    return out


def scenario_to_dict(s: Scenario) -> dict[str, Any]:
    """The scenario as TOML-shaped plain data, every key written out.

    Tuples become lists and an unbounded warehouse is ``math.inf``;
    ``scenario_from_dict(scenario_to_dict(s)) == s``.
    """
    out: dict[str, Any] = {}
    for f in dataclasses.fields(s):
        value = getattr(s, f.name)
        out[f.name] = _config_to_dict(value) if f.name in _SECTIONS else value
    return out


def scenario_to_toml(s: Scenario) -> str:
    """The scenario as a complete TOML document; loading it gives back an equal scenario.

    A relative ``layout`` path is written as it is, so it resolves against the folder the TOML
    is saved in.
    """
    header = f"# fms-bench scenario {s.name!r}: every key written out by fms.scenario.\n\n"
    return header + tomli_w.dumps(scenario_to_dict(s))


def replace_in(s: Scenario, **dotted: Any) -> Scenario:
    """A copy of ``s`` with settings replaced by dotted key, validated as a whole.

    Example: ``replace_in(s, **{"agvs.count": 1, "agvs.start": ("x100y60",)})``. A top-level
    table name (``agvs=...``) takes a config object, which replaces the table, or a mapping,
    which is merged over it key by key. Table names are applied before dotted keys.

    Args:
        s: the scenario to start from.
        **dotted: new values by dotted key (``"name"``, ``"machines.input_capacity"``, ...).

    Returns:
        The new, validated scenario.

    Raises:
        ScenarioError: on an unknown key (the closest allowed key is suggested) or a value that
            breaks a rule.
    """
    source = "replace_in"
    data = scenario_to_dict(s)
    top = _field_names(Scenario)
    ordered: Iterable[tuple[str, Any]] = sorted(dotted.items(), key=lambda kv: "." in kv[0])
    for key, value in ordered:
        head, dot, tail = key.partition(".")
        if head not in top:
            raise _unknown_key(head, head, top).with_source(source)
        if not dot:
            if head in _SECTIONS:
                cls = _SECTIONS[head]
                if isinstance(value, cls):
                    value = _config_to_dict(value)
                elif isinstance(value, Mapping):
                    value = {**data[head], **value}
                else:
                    raise ScenarioError(
                        f"{head} must be a {cls.__name__} or a mapping (got {_describe(value)})",
                        key=head,
                        source=source,
                    )
            data[head] = value
            continue
        if head not in _SECTIONS:
            raise ScenarioError(
                f"{key}: {head} is not a table; allowed tables: {', '.join(_SECTIONS)}",
                key=key,
                source=source,
            )
        allowed = _field_names(_SECTIONS[head])
        if tail not in allowed:
            raise _unknown_key(key, tail, allowed).with_source(source)
        data[head] = {**data[head], tail: value}
    return _build(data, source=source)
