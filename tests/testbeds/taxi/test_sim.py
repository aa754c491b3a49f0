"""The multi-agent taxi simulator (``testbeds/taxi/sim.py``) and its plug."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from testbeds.taxi import TESTBED
from testbeds.taxi.rules import NEXT, NearestPassenger
from testbeds.taxi.scenario import TaxiScenario
from testbeds.taxi.sim import (
    DISTANCE,
    MOVES,
    STATIONS,
    Action,
    TaxiSim,
    check_conservation,
)


class _Scripted:
    """Plays a fixed list of actions per taxi, then waits."""

    def __init__(self, script: dict[int, list[int]]) -> None:
        self.script = {taxi: list(actions) for taxi, actions in script.items()}
        self.rewards: dict[int, list[float]] = {taxi: [] for taxi in script}

    def bind(self, sim: TaxiSim, rng: np.random.Generator) -> None:
        self.sim = sim

    def act(self, taxi: int, reward: float, now: int) -> int:
        self.rewards.setdefault(taxi, []).append(reward)
        actions = self.script.get(taxi, [])
        return actions.pop(0) if actions else int(Action.WAIT)


class _Random:
    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def bind(self, sim: TaxiSim, rng: np.random.Generator) -> None:
        pass

    def act(self, taxi: int, reward: float, now: int) -> int:
        return int(self.rng.integers(10))


def test_walls_are_dietterichs() -> None:
    r0c1, r0c2 = 1, 2
    assert MOVES[r0c1][Action.EAST] == r0c1  # the wall between (0,1) and (0,2)
    assert MOVES[r0c2][Action.WEST] == r0c2
    assert MOVES[0][Action.NORTH] == 0 and MOVES[0][Action.SOUTH] == 5
    # R to G: around the wall, 8 moves; Y to B: 7 (the wall at (4,0)-(4,1) and (3,2)-(3,3)).
    assert DISTANCE[STATIONS[0]][STATIONS[1]] == 8
    assert DISTANCE[STATIONS[2]][STATIONS[3]] == 7


def test_pickup_delivery_and_illegal_rewards() -> None:
    scenario = TaxiScenario(name="one", taxis=1, rate=1.0)  # a passenger every step
    script = _Scripted({0: []})
    sim = TaxiSim(scenario, script, seed=4)
    sim.pos[0] = STATIONS[0]
    sim.run(1)  # the first arrival, the taxi waits
    where = next(k for k in range(4) if sim.station[k])
    dest = sim.station[where] - 1
    sim.pos[0] = STATIONS[where]
    script.script[0] = [int(Action.PUTDOWN), int(Action.PICK_R) + where]
    sim.run(3)
    assert sim.carry[0] == dest + 1 and sim.illegal == 1
    path = []
    cell = STATIONS[where]
    while cell != STATIONS[dest]:
        move = NEXT[cell][STATIONS[dest]]
        path.append(move)
        cell = MOVES[cell][move]
    script.script[0] = [*path, int(Action.PUTDOWN)]
    sim.run(3 + len(path) + 2)
    assert sim.delivered == 1 and sim.carry[0] == 0
    rewards = script.rewards[0]
    assert rewards[1:4] == [-1.0, -10.0, -1.0]  # wait, illegal put-down, pick-up
    assert rewards[4 + len(path)] == 19.0  # the delivery: -1 + 20
    assert sim.waits == [2]  # arrived at step 0, picked up at step 2


def test_an_arrival_at_an_occupied_station_is_refused() -> None:
    sim = TaxiSim(TaxiScenario(name="full", taxis=1, rate=1.0), _Scripted({}), seed=2)
    sim.run(200)
    assert sim.arrived == 200
    assert all(sim.station)  # nobody picks up: every station holds one passenger
    assert sim.refused == 196
    check_conservation(sim)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), taxis=st.integers(1, 4), rate=st.floats(1.0, 30.0))
def test_passengers_are_conserved_under_any_actions(seed: int, taxis: int, rate: float) -> None:
    sim = TaxiSim(TaxiScenario(name="h", taxis=taxis, rate=rate), _Random(seed), seed=seed)
    for t in range(1, 400, 7):
        sim.run(t)
        check_conservation(sim)
        assert all(0 <= c <= 4 for c in sim.carry) and all(0 <= s <= 4 for s in sim.station)


def test_the_same_seed_gives_the_same_run_bit_for_bit() -> None:
    scenario = TESTBED.load_scenario("taxi-rate10")
    one = TESTBED.simulate(scenario, NearestPassenger(), seed=5, horizon=15_000)
    two = TESTBED.simulate(scenario, NearestPassenger(), seed=5, horizon=15_000)
    other = TESTBED.simulate(scenario, NearestPassenger(), seed=6, horizon=15_000)
    assert one == two
    assert one.summary != other.summary


def test_the_nearest_passenger_rule_is_pinned() -> None:
    scenario = TESTBED.load_scenario("taxi-rate10")
    summary: dict[str, Any] = TESTBED.simulate(
        scenario, NearestPassenger(), seed=1, horizon=20_000
    ).summary
    assert summary["illegal_actions"] == 0
    assert summary["passengers_delivered"] == 1739
    assert summary["throughput_per_5000_steps"] == 417.5
    assert summary["mean_wait_steps"] == pytest.approx(6.2155688622754495, abs=0)


@pytest.mark.parametrize(
    ("scenario", "arrived", "refused", "delivered"),
    [
        # One arrival in the grid every 10 steps: about 2,000 in 20,000 steps.
        ("taxi-rate10", 2011, 270, 1739),
        # One at each of the four stations every 10 steps: four times as many, more than
        # half refused at stations still occupied; the taxis, not the arrivals, bind.
        ("taxi-rate10-per-station", 8057, 4347, 3707),
    ],
)
def test_the_two_readings_of_the_arrival_rate_are_pinned(
    scenario: str, arrived: int, refused: int, delivered: int
) -> None:
    outcome = TESTBED.simulate(
        TESTBED.load_scenario(scenario), NearestPassenger(), seed=1, horizon=20_000
    )
    summary = outcome.summary
    counts = (
        summary["passengers_arrived"],
        summary["passengers_refused"],
        summary["passengers_delivered"],
    )
    assert counts == (arrived, refused, delivered)
    # Each window's refused share is its refused over its arrived.
    col = {name: k for k, name in enumerate(outcome.columns)}
    assert sum(row[col["arrived"]] for row in outcome.rows) == arrived
    for row in outcome.rows:
        assert row[col["refused_share"]] == row[col["refused"]] / row[col["arrived"]]


def test_per_station_arrivals_come_at_each_station_at_the_rate() -> None:
    scenario = TaxiScenario(name="p", taxis=1, rate=4.0, arrivals="per-station")
    sim = TaxiSim(scenario, _Scripted({}), seed=3)
    arrivals_at = [0, 0, 0, 0]
    for t in range(1, 20_001):
        sim.run(t)
        for k in range(4):
            if sim.station[k]:
                arrivals_at[k] += 1
                assert sim.station[k] - 1 != k  # a destination among the other three
        sim.station[:] = [0, 0, 0, 0]  # emptied every step: nothing is refused
    # 20,000 steps at 1 / 4 per station: 5,000 each (a standard deviation of about 61).
    assert all(abs(count - 5000) < 250 for count in arrivals_at), arrivals_at
    assert sim.refused == 0 and sim.arrived == sum(arrivals_at)


def test_chunks_do_not_change_the_run() -> None:
    scenario = TESTBED.load_scenario("taxi-rate5")
    whole = TESTBED.simulate(scenario, NearestPassenger(), seed=2, horizon=10_000)
    reached: list[float] = []
    chunked = TESTBED.simulate(
        scenario, NearestPassenger(), seed=2, horizon=10_000, progress=reached.append
    )
    assert chunked == whole and len(reached) == 50 and reached[-1] == 10_000


def test_a_fractional_horizon_is_refused() -> None:
    scenario = TESTBED.load_scenario("taxi-rate5")
    with pytest.raises(ValueError, match=r"horizon must be a positive whole number of steps"):
        TESTBED.simulate(scenario, NearestPassenger(), seed=2, horizon=10.5)
