"""Multi-agent taxi scenarios: typed, frozen, validated, read from TOML with ``extends``.

Every key, its default and its meaning is in ``docs/testbeds.md`` (section "The multi-agent
taxi"). Unknown keys are refused by their dotted name with the closest allowed key; types
and ranges are checked; errors are ``ScenarioError`` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

import tomli_w

from fms.scenario import ScenarioError

_MAX_EXTENDS_DEPTH = 16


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
        rate: mean steps between passenger arrivals (the paper's "rate 10"); each step a
            passenger arrives with probability 1 / rate.
        reward: the taxis' rewards.
        metrics: the measures' windows.
    """

    testbed: ClassVar[str] = "taxi"

    name: str = "taxi"
    description: str = ""
    taxis: int = 2
    rate: float = 10.0
    reward: TaxiReward = field(default_factory=TaxiReward)
    metrics: TaxiMetrics = field(default_factory=TaxiMetrics)

    def __post_init__(self) -> None:
        _check(self)


def _fail(key: str, rule: str) -> ScenarioError:
    return ScenarioError(f"{key} {rule}", key=key)


def _check(scenario: TaxiScenario) -> None:
    if isinstance(scenario.taxis, bool) or not isinstance(scenario.taxis, int):
        raise _fail("taxis", f"must be an integer (got {scenario.taxis!r})")
    if not 1 <= scenario.taxis <= 8:
        raise _fail("taxis", f"must be between 1 and 8 (got {scenario.taxis})")
    if not (math.isfinite(scenario.rate) and scenario.rate >= 1.0):
        raise _fail("rate", f"must be a number of steps >= 1 (got {scenario.rate!r})")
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
_TOP = ("testbed", "extends", "name", "description", "taxis", "rate", *_SECTIONS)


def _typed(value: Any, expected: type, key: str) -> Any:
    if expected is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(key, f"must be a number (got {type(value).__name__} {value!r})")
        return float(value)
    if expected is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(key, f"must be an integer (got {type(value).__name__} {value!r})")
        return value
    if not isinstance(value, str):
        raise _fail(key, f"must be a string (got {type(value).__name__} {value!r})")
    return value


def _unknown(key: str, allowed: tuple[str, ...], prefix: str = "") -> ScenarioError:
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f"; did you mean {prefix}{close[0]!r}?" if close else ""
    names = ", ".join(prefix + name for name in allowed)
    return _fail(f"{prefix}{key}", f"is not a taxi scenario key{hint} (allowed: {names})")


def scenario_from_dict(data: dict[str, Any]) -> TaxiScenario:
    """A scenario from a resolved dict (no ``extends``); ``ScenarioError`` on any fault."""
    kwargs: dict[str, Any] = {}
    types = {"name": str, "description": str, "taxis": int, "rate": float}
    for key, value in data.items():
        if key == "testbed":
            if value != TaxiScenario.testbed:
                raise _fail("testbed", f"must be 'taxi' here (got {value!r})")
            continue
        if key in _SECTIONS:
            cls = _SECTIONS[key]
            if not isinstance(value, dict):
                raise _fail(key, "must be a table")
            fields = {f.name: f for f in dataclasses.fields(cls)}
            section: dict[str, Any] = {}
            for name, item in value.items():
                if name not in fields:
                    raise _unknown(name, tuple(fields), prefix=f"{key}.")
                expected = int if fields[name].type in (int, "int") else float
                section[name] = _typed(item, expected, f"{key}.{name}")
            kwargs[key] = cls(**section)
        elif key in types:
            kwargs[key] = _typed(value, types[key], key)
        else:
            raise _unknown(key, tuple(k for k in _TOP if k != "extends"))
    return TaxiScenario(**kwargs)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def _builtin_dir() -> Any:
    return resources.files("testbeds.data")


def builtin_scenarios() -> list[str]:
    """The built-in taxi scenarios, by name."""
    return sorted(
        entry.name.removesuffix(".toml")
        for entry in _builtin_dir().iterdir()
        if entry.name.startswith("taxi") and entry.name.endswith(".toml")
    )


def _read(text: str, label: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"not valid TOML: {error}", source=label) from None


def _resolve(source: str | Path, depth: int) -> dict[str, Any]:
    if depth > _MAX_EXTENDS_DEPTH:
        raise ScenarioError(f"extends nests deeper than {_MAX_EXTENDS_DEPTH} files", key="extends")
    if isinstance(source, str) and source in builtin_scenarios():
        label = f"{source}.toml"
        data = _read((_builtin_dir() / label).read_text(encoding="utf-8"), label)
        here: Path | None = None
    else:
        path = Path(source)
        label = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as error:
            allowed = ", ".join(builtin_scenarios())
            raise ScenarioError(
                f"cannot read scenario ({error.strerror or error}); built-in taxi scenarios: "
                f"{allowed}",
                source=label,
            ) from None
        data = _read(text, label)
        here = path.parent
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ScenarioError("extends must be a string", key="extends", source=label)
    if base in builtin_scenarios() or here is None:
        parent = _resolve(base, depth + 1)
    else:
        parent = _resolve(here / base, depth + 1)
    return _merge(parent, data)


def load_scenario(source: str | Path) -> TaxiScenario:
    """A taxi scenario from a built-in name or a TOML path (``extends`` resolved)."""
    label = (
        f"{source}.toml"
        if isinstance(source, str) and source in builtin_scenarios()
        else str(source)
    )
    try:
        return scenario_from_dict(_resolve(source, 0))
    except ScenarioError as error:
        raise error.with_source(label) from None


def scenario_to_dict(scenario: TaxiScenario) -> dict[str, Any]:
    """The resolved scenario as a plain dict, ``testbed`` first."""
    return {"testbed": scenario.testbed, **dataclasses.asdict(scenario)}


def scenario_to_toml(scenario: TaxiScenario) -> str:
    """TOML that ``load_scenario`` reads back to an equal scenario."""
    return tomli_w.dumps(scenario_to_dict(scenario))
