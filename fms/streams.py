"""Random streams: one ``SeedSequence`` per run, one ``Generator`` per source of randomness.

Every source draws from its own stream, so what one source consumes never shifts another's
numbers. Part arrivals, part types and each machine's assembly times do not depend on what the
AGVs do, so for a given seed every dispatcher sees the same ones (common random numbers).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

BATCH = 4096
"""Draws are made this many at a time: one numpy call per batch, not per action."""

MAX_SEED = 2**63 - 1
"""The largest seed: seeds are stored as signed 64-bit integers (results.csv read by pandas)."""


@dataclass(frozen=True, slots=True)
class RunStreams:
    """The named generators of one run, spawned from ``SeedSequence(seed)`` in a fixed order.

    Attributes:
        arrivals: inter-arrival times of parts.
        part_types: the type of each arriving part.
        assembly: one generator per machine, for its assembly times.
        action_times: one generator per AGV, for its primitive and idle durations.
        dispatcher: for the dispatcher's own randomness (random rules, exploration).
        machine_failures: one generator per machine, for its times between failures and
            repair times.
        agv_failures: one generator per AGV, likewise.
    """

    arrivals: np.random.Generator
    part_types: np.random.Generator
    assembly: tuple[np.random.Generator, ...]
    action_times: tuple[np.random.Generator, ...]
    dispatcher: np.random.Generator
    machine_failures: tuple[np.random.Generator, ...]
    agv_failures: tuple[np.random.Generator, ...]

    @classmethod
    def from_seed(cls, seed: int, *, n_machines: int, n_agvs: int) -> RunStreams:
        """Spawn the run's streams. The spawn order is part of the results' definition.

        Raises:
            ValueError: ``seed`` is not an integer in ``0 .. MAX_SEED``.
        """
        check_seed(seed)
        root = np.random.SeedSequence(seed)
        # The sixth child came later: spawn keys are indices, so the first five children, and
        # every number they give, are those of the runs made before failures existed.
        arrivals, part_types, assembly, action_times, dispatcher, failures = root.spawn(6)
        machine_failures, agv_failures = failures.spawn(2)
        return cls(
            arrivals=np.random.default_rng(arrivals),
            part_types=np.random.default_rng(part_types),
            assembly=tuple(np.random.default_rng(s) for s in assembly.spawn(n_machines)),
            action_times=tuple(np.random.default_rng(s) for s in action_times.spawn(n_agvs)),
            dispatcher=np.random.default_rng(dispatcher),
            machine_failures=tuple(
                np.random.default_rng(s) for s in machine_failures.spawn(n_machines)
            ),
            agv_failures=tuple(np.random.default_rng(s) for s in agv_failures.spawn(n_agvs)),
        )


def check_seed(seed: object) -> int:
    """Return ``seed`` if it is an integer in ``0 .. MAX_SEED``, else raise ValueError."""
    if (
        isinstance(seed, bool)
        or not isinstance(seed, int | np.integer)
        or not (0 <= seed <= MAX_SEED)
    ):
        raise ValueError(
            f"a seed must be an integer from 0 to {MAX_SEED} (2**63 - 1), got {seed!r}"
        )
    return int(seed)


def standard_normals(rng: np.random.Generator) -> Iterator[float]:
    """Endless standard normal draws from ``rng``, made ``BATCH`` at a time."""
    while True:
        yield from rng.standard_normal(BATCH).tolist()


def uniforms(rng: np.random.Generator, low: float, high: float) -> Iterator[float]:
    """Endless Uniform(low, high) draws from ``rng``, made ``BATCH`` at a time."""
    while True:
        yield from rng.uniform(low, high, BATCH).tolist()


def exponentials(rng: np.random.Generator) -> Iterator[float]:
    """Endless standard exponential draws (mean 1) from ``rng``, ``BATCH`` at a time."""
    while True:
        yield from rng.standard_exponential(BATCH).tolist()


def categorical(rng: np.random.Generator, probabilities: tuple[float, ...]) -> Iterator[int]:
    """Endless 0-based category draws with the given probabilities, ``BATCH`` at a time."""
    cumulative = np.cumsum(probabilities)
    cumulative[-1] = 1.0  # guard the last bin against rounding
    while True:
        yield from np.searchsorted(cumulative, rng.random(BATCH), side="right").tolist()


def truncated_normal(
    normals: Iterator[float], mean: float, sd: float, floor: float
) -> Iterator[float]:
    """Normal(mean, sd) truncated below at ``floor``: draws under it are drawn again."""
    for z in normals:
        value = mean + sd * z
        if value >= floor:
            yield value
