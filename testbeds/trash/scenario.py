"""Trash-collection scenarios: typed, frozen, validated, read from TOML with ``extends``.

Every key, its default and its meaning is in ``docs/trash.md`` (section 6). Unknown keys are
refused by their dotted name with the closest allowed key; types and ranges are checked;
errors are ``ScenarioError`` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import tomli_w

from testbeds.scenario_files import (
    ScenarioFiles,
    check_table,
    fail,
    testbed_key,
    typed,
    unknown,
)
from testbeds.trash.world import (
    FIGURE_1,
    PAPER_STARTS,
    SINGLE_START,
    Durations,
    Heading,
    Pose,
)


@dataclass(frozen=True, kw_only=True)
class Robots:
    """The robots.

    Attributes:
        start: where each robot starts: as many robots as poses (1 or 2).
        single_start: where a single-robot learner's robot starts (the paper's Section 4.1:
            the middle of Room 1), whatever ``start`` says.
        capacity: how many cans' trash a robot carries at once (1 or 2).
    """

    start: tuple[Pose, ...] = PAPER_STARTS
    single_start: Pose = SINGLE_START
    capacity: int = 1


@dataclass(frozen=True, kw_only=True)
class Episodes:
    """How episodes run.

    Attributes:
        max_steps: an episode not done after this many steps is cut (and counted as cut).
    """

    max_steps: int = 5000


@dataclass(frozen=True, kw_only=True)
class TrashMetrics:
    """How a run is measured.

    Attributes:
        tail_share: the final means cover this share of the episodes, at the run's end.
    """

    tail_share: float = 0.1


@dataclass(frozen=True, kw_only=True)
class TrashScenario:
    """One trash-collection set-up (the paper's Section 4.1).

    Attributes:
        name: the scenario's name (run directories, reports).
        description: one line or more for ``fms-bench list``.
        robots: the robots.
        durations: how many steps each behaviour lasts.
        episodes: the episodes' cut.
        metrics: the measures.
    """

    testbed: ClassVar[str] = "trash"

    name: str = "trash"
    description: str = ""
    robots: Robots = field(default_factory=Robots)
    durations: Durations = field(default_factory=Durations)
    episodes: Episodes = field(default_factory=Episodes)
    metrics: TrashMetrics = field(default_factory=TrashMetrics)

    def __post_init__(self) -> None:
        _check(self)


_fail = fail


_CELLS = frozenset(FIGURE_1.cells())


def _check_pose(pose: Pose, key: str) -> None:
    if (pose.x, pose.y) not in _CELLS:
        raise _fail(
            key,
            f"is not a cell of the layout (got x = {pose.x}, y = {pose.y}; rooms and "
            "corridor: docs/trash.md section 1)",
        )


def _check(scenario: TrashScenario) -> None:
    starts = scenario.robots.start
    if not 1 <= len(starts) <= 2:
        raise _fail("robots.start", f"must list 1 or 2 robots (got {len(starts)})")
    for k, pose in enumerate(starts):
        _check_pose(pose, f"robots.start[{k}]")
    _check_pose(scenario.robots.single_start, "robots.single_start")
    if scenario.robots.capacity not in (1, 2):
        raise _fail("robots.capacity", f"must be 1 or 2 (got {scenario.robots.capacity!r})")
    if scenario.episodes.max_steps < 1:
        raise _fail("episodes.max_steps", f"must be >= 1 (got {scenario.episodes.max_steps})")
    if not 0.0 < scenario.metrics.tail_share <= 1.0:
        raise _fail("metrics.tail_share", f"must be in (0, 1] (got {scenario.metrics.tail_share})")


_HEADINGS = tuple(h.name for h in Heading)


def _int(value: Any, key: str, low: int = 1) -> int:
    value = typed(value, int, key)
    if value < low:
        raise _fail(key, f"must be >= {low} (got {value})")
    return value


def _pose(value: Any, key: str) -> Pose:
    if not isinstance(value, dict):
        raise _fail(key, f'must be a table {{x = ..., y = ..., heading = "N"}} (got {value!r})')
    for name in value:
        if name not in ("x", "y", "heading"):
            raise unknown(name, ("x", "y", "heading"), prefix=f"{key}.")
    if set(value) != {"x", "y", "heading"}:
        missing = ", ".join(sorted({"x", "y", "heading"} - set(value)))
        raise _fail(key, f"needs x, y and heading (missing: {missing})")
    heading = value["heading"]
    if heading not in _HEADINGS:
        raise _fail(f"{key}.heading", f"must be one of {', '.join(_HEADINGS)} (got {heading!r})")
    pose = Pose(_int(value["x"], f"{key}.x", 0), _int(value["y"], f"{key}.y", 0), Heading[heading])
    _check_pose(pose, key)
    return pose


_TOP = ("testbed", "name", "description", "robots", "durations", "episodes", "metrics")
_DURATIONS = tuple(f.name for f in dataclasses.fields(Durations))


def scenario_from_dict(data: dict[str, Any]) -> TrashScenario:
    """A scenario from a resolved dict (no ``extends``); ``ScenarioError`` on any fault."""
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key == "testbed":
            testbed_key(value, TrashScenario.testbed)
        elif key in ("name", "description"):
            kwargs[key] = typed(value, str, key)
        elif key == "robots":
            table = check_table(value, key, ("start", "single_start", "capacity"))
            robots: dict[str, Any] = {}
            if "start" in table:
                starts = table["start"]
                if not isinstance(starts, list):
                    raise _fail("robots.start", "must be a list of poses")
                robots["start"] = tuple(
                    _pose(item, f"robots.start[{k}]") for k, item in enumerate(starts)
                )
            if "single_start" in table:
                robots["single_start"] = _pose(table["single_start"], "robots.single_start")
            if "capacity" in table:
                robots["capacity"] = _int(table["capacity"], "robots.capacity")
            kwargs[key] = Robots(**robots)
        elif key == "durations":
            table = check_table(value, key, _DURATIONS)
            kwargs[key] = Durations(
                **{name: _int(item, f"durations.{name}") for name, item in table.items()}
            )
        elif key == "episodes":
            table = check_table(value, key, ("max_steps",))
            kwargs[key] = Episodes(
                **{name: _int(item, f"episodes.{name}") for name, item in table.items()}
            )
        elif key == "metrics":
            table = check_table(value, key, ("tail_share",))
            share = table.get("tail_share", TrashMetrics.tail_share)
            kwargs[key] = TrashMetrics(tail_share=typed(share, float, "metrics.tail_share"))
        else:
            raise unknown(key, _TOP)
    return TrashScenario(**kwargs)


_FILES = ScenarioFiles("testbeds.trash")


def builtin_scenarios() -> list[str]:
    """The built-in trash scenarios, by name."""
    return _FILES.builtin()


def load_scenario(source: str | Path) -> TrashScenario:
    """A trash scenario from a built-in name or a TOML path (``extends`` resolved)."""
    return _FILES.load(source, scenario_from_dict)


def _pose_dict(pose: Pose) -> dict[str, Any]:
    return {"x": pose.x, "y": pose.y, "heading": pose.heading.name}


def scenario_to_dict(scenario: TrashScenario) -> dict[str, Any]:
    """The resolved scenario as a plain dict, ``testbed`` first."""
    robots = scenario.robots
    return {
        "testbed": scenario.testbed,
        "name": scenario.name,
        "description": scenario.description,
        "robots": {
            "start": [_pose_dict(pose) for pose in robots.start],
            "single_start": _pose_dict(robots.single_start),
            "capacity": robots.capacity,
        },
        "durations": dataclasses.asdict(scenario.durations),
        "episodes": dataclasses.asdict(scenario.episodes),
        "metrics": dataclasses.asdict(scenario.metrics),
    }


def scenario_to_toml(scenario: TrashScenario) -> str:
    """TOML that ``load_scenario`` reads back to an equal scenario."""
    return tomli_w.dumps(scenario_to_dict(scenario))
