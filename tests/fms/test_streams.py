"""Tests for fms.streams: one stream per source of randomness, so that every dispatcher sees
the same arrivals and the same assembly times for a seed (common random numbers)."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
import pytest

import dispatchers
from fms.layout import Layout
from fms.plant import MachineState, Plant
from fms.scenario import Scenario
from fms.streams import (
    BATCH,
    MAX_SEED,
    RunStreams,
    categorical,
    standard_normals,
    truncated_normal,
    uniforms,
)

RULES = ("fcfs", "hqf", "nsf", "mroqs", "random")




def take(it: Any, n: int) -> list[Any]:
    return [next(it) for _ in range(n)]


# --------------------------------------------------------------------------- the streams


def draws(streams: RunStreams) -> dict[str, np.ndarray]:
    return {
        "arrivals": streams.arrivals.random(50),
        "part_types": streams.part_types.random(50),
        **{f"assembly{i}": g.random(50) for i, g in enumerate(streams.assembly)},
        **{f"action{k}": g.random(50) for k, g in enumerate(streams.action_times)},
        "dispatcher": streams.dispatcher.random(50),
    }


def test_same_seed_same_draws() -> None:
    a = draws(RunStreams.from_seed(3, n_machines=4, n_agvs=4))
    b = draws(RunStreams.from_seed(3, n_machines=4, n_agvs=4))
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_different_seed_different_draws() -> None:
    a = draws(RunStreams.from_seed(3, n_machines=4, n_agvs=4))
    b = draws(RunStreams.from_seed(4, n_machines=4, n_agvs=4))
    for key in a:
        assert not np.array_equal(a[key], b[key]), key


def test_streams_are_distinct() -> None:
    values = draws(RunStreams.from_seed(3, n_machines=4, n_agvs=4))
    firsts = {float(v[0]) for v in values.values()}
    assert len(firsts) == len(values)


def test_plant_streams_do_not_depend_on_fleet_size() -> None:
    # Arrivals, part types and assembly times come before the AGVs in the spawn order and
    # do not change with the number of AGVs; the dispatcher's stream does not either.
    two = RunStreams.from_seed(8, n_machines=4, n_agvs=2)
    four = RunStreams.from_seed(8, n_machines=4, n_agvs=4)
    np.testing.assert_array_equal(two.arrivals.random(10), four.arrivals.random(10))
    np.testing.assert_array_equal(two.part_types.random(10), four.part_types.random(10))
    for g2, g4 in zip(two.assembly, four.assembly, strict=True):
        np.testing.assert_array_equal(g2.random(10), g4.random(10))
    for g2, g4 in zip(two.action_times, four.action_times[:2], strict=True):
        np.testing.assert_array_equal(g2.random(10), g4.random(10))
    np.testing.assert_array_equal(two.dispatcher.random(10), four.dispatcher.random(10))


def test_uniforms_stay_in_bounds_and_cross_batches() -> None:
    rng = np.random.default_rng(0)
    values = take(uniforms(rng, 4 - math.sqrt(3), 4 + math.sqrt(3)), 2 * BATCH + 5)
    assert all(4 - math.sqrt(3) <= v < 4 + math.sqrt(3) for v in values)
    assert np.mean(values) == pytest.approx(4.0, abs=0.05)
    assert np.var(values) == pytest.approx(1.0, abs=0.05)
    assert all(type(v) is float for v in values[:3])


def test_categorical_follows_the_mix() -> None:
    mix = (0.20, 0.28, 0.22, 0.30)
    values = take(categorical(np.random.default_rng(1), mix), 5 * BATCH)
    assert set(values) == {0, 1, 2, 3}
    assert all(type(v) is int for v in values[:3])
    freq = np.bincount(values, minlength=4) / len(values)
    np.testing.assert_allclose(freq, mix, atol=0.015)


def test_categorical_never_draws_an_impossible_type() -> None:
    values = take(categorical(np.random.default_rng(2), (0.0, 1.0, 0.0)), BATCH)
    assert set(values) == {1}


def test_truncated_normal_redraws_below_the_floor() -> None:
    normals = iter([-3.0, 0.5, -0.2, 2.0, -1.0])
    # mean 1, sd 1, floor 0.5: 1 - 3 and 1 - 1 are redrawn; 1 - 0.2 = 0.8 is kept.
    assert list(truncated_normal(normals, 1.0, 1.0, 0.5)) == [1.5, 0.8, 3.0]


def test_standard_normals_are_the_generators_draws() -> None:
    values = take(standard_normals(np.random.default_rng(5)), BATCH + 3)
    expected = np.random.default_rng(5).standard_normal(2 * BATCH)[: BATCH + 3]
    np.testing.assert_array_equal(values, expected)


# --------------------------------------------------------------------------- common random numbers


class RecordingQueue(deque[float]):
    """A warehouse queue that records every part put into it."""

    def __init__(self, log: list[tuple[float, int]], part_type: int) -> None:
        super().__init__()
        self.log = log
        self.part_type = part_type

    def append(self, x: float) -> None:
        self.log.append((x, self.part_type))
        super().append(x)


def record_run(
    scenario: Scenario, layout: Layout, rule: str, seed: int, horizon: float
) -> tuple[Plant, list[tuple[float, int]], list[list[float]]]:
    """Run with the warehouse arrivals and each machine's assembly durations recorded."""
    plant = Plant(scenario, layout, dispatchers.make(rule), seed=seed)
    arrivals: list[tuple[float, int]] = []
    plant.warehouse = [RecordingQueue(arrivals, i) for i in range(plant.n_types)]
    jobs: list[list[float]] = [[] for _ in range(plant.n_types)]
    busy_since = [0.0] * plant.n_types
    # After every event, each machine whose state changed (its ``_machine_since`` moved):
    # a busy spell that ended, a busy spell that began. An observer of the run, not a
    # method set on the plant, which is compiled (mypyc, setup.py). A machine never ends
    # and starts a busy spell at one instant (an assembly lasts at least min_duration_s),
    # so a state seen busy before and after a change is a spell that ended and one that
    # began.
    seen = [(plant._machine_since[i], plant.machine_state[i]) for i in range(plant.n_types)]

    def observe() -> None:
        for i in range(plant.n_types):
            since, state = plant._machine_since[i], plant.machine_state[i]
            if since != seen[i][0]:
                if seen[i][1] == MachineState.BUSY:
                    jobs[i].append(since - busy_since[i])
                if state == MachineState.BUSY:
                    busy_since[i] = since
            seen[i] = (since, state)

    plant.run(until=horizon, observer=observe)
    return plant, arrivals, jobs


@pytest.fixture(scope="module")
def crn_runs(paper: Scenario, layout: Layout) -> dict[str, Any]:
    return {rule: record_run(paper, layout, rule, 3, 3000.0) for rule in RULES}


def test_every_rule_sees_the_same_arrivals(crn_runs: dict[str, Any]) -> None:
    plant0, arrivals0, _ = crn_runs["nsf"]
    assert plant0.parts_arrived == len(arrivals0) > 700
    for rule in RULES:
        plant, arrivals, _ = crn_runs[rule]
        assert plant.parts_arrived == plant0.parts_arrived, rule
        assert arrivals == arrivals0, rule


def test_arrivals_are_the_streams_draws(paper: Scenario, crn_runs: dict[str, Any]) -> None:
    _, arrivals, _ = crn_runs["fcfs"]
    streams = RunStreams.from_seed(3, n_machines=4, n_agvs=4)
    low, high = paper.arrivals.interarrival_bounds
    gaps = take(uniforms(streams.arrivals, low, high), len(arrivals))
    types = take(categorical(streams.part_types, paper.arrivals.part_mix), len(arrivals))
    np.testing.assert_allclose([t for t, _ in arrivals], np.cumsum(gaps), rtol=1e-12)
    assert [i for _, i in arrivals] == types


def test_every_rule_sees_the_same_assembly_times(paper: Scenario, crn_runs: dict[str, Any]) -> None:
    streams = RunStreams.from_seed(3, n_machines=4, n_agvs=4)
    machines = paper.machines
    for i in range(4):
        durations = truncated_normal(
            standard_normals(streams.assembly[i]),
            machines.assembly_mean_s[i],
            machines.assembly_sd_s,
            paper.agvs.min_duration_s,
        )
        # Job k of machine i lasts the k-th draw of its stream, whatever the dispatcher did.
        expected = take(durations, 300)
        for rule in RULES:
            jobs = crn_runs[rule][2][i]
            assert len(jobs) > 3000 / machines.assembly_mean_s[i] / 2, (rule, i)
            np.testing.assert_allclose(jobs, expected[: len(jobs)], rtol=1e-9, atol=1e-9)


def test_other_seed_other_arrivals(paper: Scenario, layout: Layout) -> None:
    _, a, _ = record_run(paper, layout, "nsf", 3, 300.0)
    _, b, _ = record_run(paper, layout, "nsf", 4, 300.0)
    assert a != b


@pytest.mark.parametrize("seed", [-1, 2**63, 99999999999999999999999, True, 1.0])
def test_a_seed_outside_0_to_max_seed_is_refused(seed: object) -> None:
    with pytest.raises(
        ValueError, match=r"a seed must be an integer from 0 to 9223372036854775807"
    ):
        RunStreams.from_seed(seed, n_machines=4, n_agvs=4)  # type: ignore[arg-type]


def test_the_largest_seed_spawns_streams() -> None:
    streams = RunStreams.from_seed(MAX_SEED, n_machines=2, n_agvs=1)
    assert MAX_SEED == 2**63 - 1 and len(streams.assembly) == 2
