"""The scenario dataclasses: every setting of one benchmark plant, as typed, frozen, validated data.

A :class:`Scenario` holds everything the simulation needs besides the layout itself: part
arrivals, machines and buffers, the AGV fleet and its action times, the reward and the
throughput metrics. Every field defaults to the paper's value (Ghavamzadeh, Mahadevan & Makar,
Section 4.2 and Table 1) or, where the paper is silent, to this project's documented choice
(``docs/model.md``, section 11), so ``Scenario()`` is the paper's plant.

Types are checked by ``fms.loader.coerce`` (integers are accepted where numbers are expected,
booleans never where integers are), and every constraint is checked in ``__post_init__``,
whether a scenario comes from a file, a dict or a direct constructor call. Errors are
:class:`ScenarioError` (a ``ValueError``) naming the dotted key; the file loader
(``fms.scenario.files``) adds the file.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import Any, ClassVar

from fms.loader import FileError, coerce

SCORES = ("throughput", "flow_time")
"""The allowed values of ``metrics.score`` (see :class:`MetricsConfig`)."""

PART_MIX_TOLERANCE = 1e-9
"""How far ``arrivals.part_mix`` may sum away from 1."""


class ScenarioError(FileError, ValueError):
    """A scenario that cannot be read or breaks a rule.

    The message names the source (file path, ``<dict>``, ...) when there is one, then the dotted
    key, then the rule, e.g. ``paper.toml: arrivals.part_mix must sum to 1 (got 0.95)``
    (:class:`fms.loader.FileError`: ``message``, ``key``, ``source``, ``with_source``).
    """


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
        key = f"{section}.{f.name}" if section else f.name
        new = coerce(value, types[f.name], key, error=ScenarioError)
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

    testbed: ClassVar[str] = "plant"
    """The testbed the scenario belongs to (a scenario file's ``testbed`` key)."""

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


SECTIONS: dict[str, type] = {
    "arrivals": ArrivalConfig,
    "machines": MachineConfig,
    "agvs": AgvConfig,
    "breakdowns": BreakdownConfig,
    "reward": RewardConfig,
    "metrics": MetricsConfig,
}
"""Top-level TOML tables and the dataclass each one builds."""
