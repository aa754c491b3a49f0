"""Multi-agent taxi scenarios: typed, frozen, validated, read from TOML with ``extends``.

Every key, its default and its meaning is in ``docs/testbeds.md`` (section "The multi-agent
taxi"). Unknown keys are refused by their dotted name with the closest allowed key; types
and ranges are checked; errors are ``ScenarioError`` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import tomli_w

from testbeds.scenario_files import ScenarioFiles, describe, fail, testbed_key, typed, unknown


@dataclass(frozen=True, kw_only=True)
class TaxiReward:
    """Dietterich's taxi rewards, per taxi and step.

    Attributes:
        step: every primitive action, waiting included (a cost of time).
        delivery: added to ``step`` for a put-down at the passenger's destination.
        illegal: replaces ``step`` for a pick-up or put-down that cannot happen there.
    """

    step: float = -1.0
    delivery: float = 20.0
    illegal: float = -10.0


@dataclass(frozen=True, kw_only=True)
class TaxiMetrics:
    """How the run is measured.

    Attributes:
        window_steps: the time-series window and the paper's unit of throughput (5,000).
        tail_share: the share of the run, at its end, that the final means cover.
    """

    window_steps: int = 5000
    tail_share: float = 0.1


@dataclass(frozen=True, kw_only=True)
class TaxiScenario:
    """One multi-agent taxi set-up (the paper's Section 6).

    Attributes:
        name: the scenario's name (run directories, reports).
        description: one line or more for ``fms-bench list``.
        taxis: how many taxis share the grid.
        rate: mean steps between passenger arrivals (the paper's "rate 10"), where
            ``arrivals`` says.
        arrivals: how the paper's "one passenger arrives at stations every ``rate`` time
            steps" is read, one of ``ARRIVALS``: ``"grid"`` (the default), one arrival in
            the whole grid every ``rate`` steps on average (each step a passenger arrives
            with probability 1 / rate, at a uniformly random station); ``"per-station"``,
            one at each station every ``rate`` steps on average (each step each station
            gets a passenger with probability 1 / rate), four times as many.
        reward: the taxis' rewards.
        metrics: the measures' windows.
    """

    testbed: ClassVar[str] = "taxi"

    name: str = "taxi"
    description: str = ""
    taxis: int = 2
    rate: float = 10.0
    arrivals: str = "grid"
    reward: TaxiReward = field(default_factory=TaxiReward)
    metrics: TaxiMetrics = field(default_factory=TaxiMetrics)

    def __post_init__(self) -> None:
        _check(self)


ARRIVALS = ("grid", "per-station")
"""The readings of the paper's arrival rate a taxi scenario's ``arrivals`` takes."""

_fail = fail


def _check(scenario: TaxiScenario) -> None:
    if isinstance(scenario.taxis, bool) or not isinstance(scenario.taxis, int):
        raise _fail("taxis", f"must be an integer (got {scenario.taxis!r})")
    if not 1 <= scenario.taxis <= 8:
        raise _fail("taxis", f"must be between 1 and 8 (got {scenario.taxis})")
    if not (math.isfinite(scenario.rate) and scenario.rate >= 1.0):
        raise _fail("rate", f"must be a number of steps >= 1 (got {scenario.rate!r})")
    if scenario.arrivals not in ARRIVALS:
        allowed = ", ".join(repr(a) for a in ARRIVALS)
        raise _fail("arrivals", f"must be one of {allowed} (got {scenario.arrivals!r})")
    window = scenario.metrics.window_steps
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise _fail("metrics.window_steps", f"must be a positive integer (got {window!r})")
    if not 0.0 < scenario.metrics.tail_share <= 1.0:
        raise _fail(
            "metrics.tail_share", f"must be in (0, 1] (got {scenario.metrics.tail_share!r})"
        )
    for name in ("step", "delivery", "illegal"):
        value = getattr(scenario.reward, name)
        if not math.isfinite(value):
            raise _fail(f"reward.{name}", f"must be a finite number (got {value!r})")


_SECTIONS: dict[str, type] = {"reward": TaxiReward, "metrics": TaxiMetrics}
_TOP = ("testbed", "extends", "name", "description", "taxis", "rate", "arrivals", *_SECTIONS)


def scenario_from_dict(data: dict[str, Any]) -> TaxiScenario:
    """A scenario from a resolved dict (no ``extends``); ``ScenarioError`` on any fault."""
    kwargs: dict[str, Any] = {}
    types = {"name": str, "description": str, "taxis": int, "rate": float, "arrivals": str}
    for key, value in data.items():
        if key == "testbed":
            testbed_key(value, TaxiScenario.testbed)
            continue
        if key in _SECTIONS:
            cls = _SECTIONS[key]
            if not isinstance(value, dict):
                raise _fail(key, f"must be a table (got {describe(value)})")
            fields = {f.name: f for f in dataclasses.fields(cls)}
            section: dict[str, Any] = {}
            for name, item in value.items():
                if name not in fields:
                    raise unknown(name, tuple(fields), prefix=f"{key}.")
                expected = int if fields[name].type in (int, "int") else float
                section[name] = typed(item, expected, f"{key}.{name}")
            kwargs[key] = cls(**section)
        elif key in types:
            kwargs[key] = typed(value, types[key], key)
        else:
            raise unknown(key, tuple(k for k in _TOP if k != "extends"))
    return TaxiScenario(**kwargs)


_FILES = ScenarioFiles("testbeds.taxi")


def builtin_scenarios() -> list[str]:
    """The built-in taxi scenarios, by name."""
    return _FILES.builtin()


def load_scenario(source: str | Path) -> TaxiScenario:
    """A taxi scenario from a built-in name or a TOML path (``extends`` resolved)."""
    return _FILES.load(source, scenario_from_dict)


def scenario_to_dict(scenario: TaxiScenario) -> dict[str, Any]:
    """The resolved scenario as a plain dict, ``testbed`` first."""
    return {"testbed": scenario.testbed, **dataclasses.asdict(scenario)}


def scenario_to_toml(scenario: TaxiScenario) -> str:
    """TOML that ``load_scenario`` reads back to an equal scenario."""
    return tomli_w.dumps(scenario_to_dict(scenario))
