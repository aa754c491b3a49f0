"""Exploration and learning-rate schedules, and the action-selection rules that use them.

A schedule maps the learner's clock (simulated seconds, or steps for domains without a clock)
to a value. They are plain objects with a ``value(now)`` method; none holds random state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol


class Schedule(Protocol):
    """A value that changes with the learner's clock."""

    def value(self, now: float) -> float:
        """The value at time ``now``."""
        ...

    def next_change(self, now: float) -> float:
        """The first time after ``now`` at which the value may change (for caching)."""
        ...


@dataclass(frozen=True)
class Constant:
    """The same value at all times."""

    start: float

    def value(self, now: float) -> float:
        """``start``."""
        return self.start

    def next_change(self, now: float) -> float:
        """Never."""
        return math.inf


@dataclass(frozen=True)
class HoldThenDivide:
    """Hold ``start`` until ``hold``, then divide by ``divisor`` every ``every`` time units.

    The paper's AGV exploration: epsilon 0.3, held, then divided by 1.01 every 60 s.
    ``floor`` keeps a little exploration forever (0 for none).
    """

    start: float
    hold: float
    every: float = 60.0
    divisor: float = 1.01
    floor: float = 0.0

    def value(self, now: float) -> float:
        """The held or decayed value."""
        if now <= self.hold:
            return self.start
        steps = math.floor((now - self.hold) / self.every)
        return max(self.floor, self.start / self.divisor**steps)

    def next_change(self, now: float) -> float:
        """The end of the hold, then every ``every``."""
        if now < self.hold:
            return self.hold
        return self.hold + (math.floor((now - self.hold) / self.every) + 1) * self.every


@dataclass(frozen=True)
class DivideBySelf:
    """Every ``every`` time units, ``x <- x / (1 + x)`` (the paper's taxi exploration)."""

    start: float
    every: float

    def value(self, now: float) -> float:
        """After k periods x_k = x0 / (1 + k x0), the closed form of x <- x / (1 + x)."""
        k = math.floor(now / self.every)
        return self.start / (1.0 + k * self.start)

    def next_change(self, now: float) -> float:
        """Every ``every``."""
        return (math.floor(now / self.every) + 1) * self.every


SCHEDULE_KINDS = ("constant", "paper", "divide-by-self")
"""Names accepted by ``make_schedule``."""


def make_schedule(spec: float | Mapping[str, Any]) -> Schedule:
    """Build a schedule from a number (constant) or a table such as
    ``{"kind": "paper", "start": 0.3, "hold": 2000, "every": 60, "divisor": 1.01}``.
    """
    if isinstance(spec, int | float) and not isinstance(spec, bool):
        if not math.isfinite(spec):
            raise ValueError(f"a schedule's value must be finite (got {spec})")
        return Constant(float(spec))
    if not isinstance(spec, Mapping):
        raise ValueError(f"a schedule is a number or a table, not {spec!r}")
    options = dict(spec)
    kind = options.pop("kind", "constant")
    for name, value in options.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"schedule {kind!r}: {name} must be a number (got {value!r})")
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"schedule {kind!r}: {name} must be finite and >= 0 (got {value})")
    if kind == "paper" and options.get("divisor", 1.01) < 1:
        raise ValueError("schedule 'paper': divisor must be >= 1")
    try:
        if kind == "constant":
            return Constant(**options)
        if kind == "paper":
            return HoldThenDivide(**options)
        if kind == "divide-by-self":
            return DivideBySelf(**options)
    except TypeError as error:
        raise ValueError(f"schedule {kind!r}: {error}") from None
    raise ValueError(f"unknown schedule kind {kind!r}; allowed: {', '.join(SCHEDULE_KINDS)}")
