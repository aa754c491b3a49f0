"""Tests for fms.plant: the invariants (conservation of parts, buffer bounds, claims), zone
control, a finite warehouse, blocked machines, and a property test over random small plants."""

from __future__ import annotations

import math
import re
from collections.abc import Callable

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dispatchers
from dispatchers.base import TaskRule
from fms.layout import Layout, load_layout
from fms.metrics import ceiling
from fms.plant import InvariantError, MachineState, Plant, default_starts
from fms.run import simulate
from fms.scenario import (
    ArrivalConfig,
    MachineConfig,
    Scenario,
    ScenarioError,
    load_scenario,
    replace_in,
)

RULES = ("fcfs", "hqf", "nsf", "mroqs", "random")
SCENARIOS = ("paper", "paper-slow", "paper-cap1")




def assert_conserved(plant: Plant) -> None:
    where = plant.parts_in_system()
    assert sum(where.values()) == plant.parts_arrived, where


# --------------------------------------------------------------------------- conservation


@pytest.mark.parametrize("scenario_name", SCENARIOS)
@pytest.mark.parametrize("rule", RULES)
def test_debug_run_keeps_invariants_under_every_rule(
    scenario_name: str, rule: str, layout: Layout
) -> None:
    scenario = load_scenario(scenario_name)
    # 2 s primitives make a run cheap but the first deliveries late.
    horizon = 1500 if scenario.agvs.primitive_mean_s > 1 else 600
    # debug=True checks every invariant after every simulation event.
    result = simulate(
        scenario, dispatchers.make(rule), seed=11, horizon_s=horizon, layout=layout, debug=True
    )
    plant = result.plant
    assert_conserved(plant)
    assert plant.parts_arrived > 100  # one part per 4 s
    assert plant.assemblies_delivered > 0
    # The rules only choose open requests and the plant reserves what they serve, so no
    # load or unload ever fails.
    assert sum(plant.failed_actions) == 0
    assert max(plant.max_input) <= scenario.machines.input_capacity
    assert max(plant.max_output) <= scenario.machines.output_capacity
    assert result.summary["parts_in_system"] == plant.parts_in_system()


def test_corrupted_buffer_breaks_conservation(paper: Scenario, layout: Layout) -> None:
    plant = simulate(paper, dispatchers.make("nsf"), seed=1, horizon_s=300, layout=layout).plant
    plant.check_invariants()  # a sound state passes
    plant.input_buffer[0].append((0.0, 0.0))  # a part from nowhere
    with pytest.raises(InvariantError, match=r"parts not conserved at t=300"):
        plant.check_invariants()


def test_lost_part_breaks_conservation(paper: Scenario, layout: Layout) -> None:
    plant = simulate(paper, dispatchers.make("nsf"), seed=1, horizon_s=300, layout=layout).plant
    plant.parts_arrived += 1  # a part that arrived but is nowhere
    with pytest.raises(InvariantError, match="not conserved"):
        plant.check_invariants()


def _overfill_p2(plant: Plant) -> None:
    plant.output_buffer[1].extend([(0.0, 0.0)] * 4)
    plant.parts_arrived += 4  # conserved, so that the capacity rule is what breaks


def _overbook_d3(plant: Plant) -> None:
    plant.input_reserved[2] = 4


def _negative_d1_reservation(plant: Plant) -> None:
    plant.input_reserved[0] = -1


def _claim_missing_assembly(plant: Plant) -> None:
    plant.output_claimed[3] = 1


def _negative_part_claim(plant: Plant) -> None:
    plant.warehouse_claimed[0] = -1


@pytest.mark.parametrize(
    ("corrupt", "message"),
    [
        (_overfill_p2, "P2 over capacity"),
        (_overbook_d3, "D3 over capacity with its reservations"),
        (_negative_d1_reservation, "D1 reservations negative"),
        (_claim_missing_assembly, "P4 claims out of range"),
        (_negative_part_claim, "warehouse claims of type 1 out of range"),
    ],
)
def test_each_invariant_is_checked(
    paper: Scenario, layout: Layout, corrupt: Callable[[Plant], None], message: str
) -> None:
    plant = Plant(paper, layout, dispatchers.make("nsf"), seed=0)
    plant.check_invariants()
    corrupt(plant)
    with pytest.raises(InvariantError, match=message):
        plant.check_invariants()


# --------------------------------------------------------------------------- zone control


def test_zone_control_never_puts_two_agvs_on_one_node(paper: Scenario, layout: Layout) -> None:
    scenario = replace_in(paper, **{"agvs.zone_control": True})
    plant = Plant(scenario, layout, dispatchers.make("nsf"), seed=5, debug=True)
    env = plant.env
    while env.peek() < 600:
        env.step()
        # agv_location changes only when a move ends; the node being entered is held too.
        assert len(set(plant.agv_location)) == plant.n_agvs
        plant.check_invariants()  # includes "two AGVs share a location under zone control"
    assert_conserved(plant)
    assert plant.assemblies_delivered > 0


def test_zone_control_counts_waiting_time(paper: Scenario, layout: Layout) -> None:
    # Four AGVs start nose to tail in the warehouse aisle, so some must wait.
    scenario = replace_in(paper, **{"agvs.zone_control": True})
    result = simulate(
        scenario, dispatchers.make("fcfs"), seed=2, horizon_s=600, layout=layout, debug=True
    )
    shares = result.summary["agv_time_shares"]
    assert isinstance(shares, dict)
    assert shares["waiting"] >= 0.0
    assert sum(row[5] for row in result.plant.agv_time) > 0.0  # AgvActivity.WAITING
    assert math.isclose(sum(shares.values()), 1.0)


class _OneStepEach:
    """AGV 0 idles until 5 s, then moves one node on; AGV 1 moves one node on at once."""

    level = "primitive"

    def bind(self, plant: Plant, rng: object) -> None:
        self.plant = plant
        self.start = list(plant.agv_location)

    def decide(self, agv: int) -> int:
        from fms.actions import Primitive

        plant = self.plant
        go = plant.agv_location[agv] == self.start[agv] and (agv == 1 or plant.now >= 5.0)
        return int(Primitive.FORWARD if go else Primitive.IDLE)


def test_zone_control_says_which_nodes_are_occupied_and_awaited(
    paper: Scenario, layout: Layout
) -> None:
    # AGV 1 (x100y75, heading south) drives into AGV 0 (x100y70), which idles until 5 s.
    starts = ("x100y70", "x100y75")
    ahead, behind = (layout.index(node) for node in starts)
    for zones in (True, False):
        scenario = replace_in(
            paper, **{"agvs.count": 2, "agvs.start": starts, "agvs.zone_control": zones}
        )
        plant = Plant(scenario, layout, _OneStepEach(), seed=1, debug=True)  # type: ignore[arg-type]
        plant.run(until=0.5)
        assert (plant.awaited(ahead), plant.awaited(behind)) == (zones, False)
        assert (plant.occupied(ahead), plant.occupied(behind)) == (zones, zones)
        plant.run(until=10.0)  # AGV 0 has moved on one node, AGV 1 has taken its place
        assert plant.agv_location == [layout.index("x100y65"), ahead]
        assert not any(plant.awaited(node) for node in range(len(layout.node_ids)))
        assert sum(map(plant.occupied, range(len(layout.node_ids)))) == (2 if zones else 0)


def test_zone_control_rejects_shared_start(paper: Scenario, layout: Layout) -> None:
    # The scenario refuses shared starts with zone control on; a hand-made one is refused by
    # the plant as well.
    scenario = replace_in(paper, **{"agvs.count": 2, "agvs.start": ("x100y60", "x100y60")})
    object.__setattr__(scenario.agvs, "zone_control", True)
    with pytest.raises(ValueError, match="distinct AGV start locations"):
        Plant(scenario, layout, dispatchers.make("nsf"), seed=0)


# --------------------------------------------------------------------------- finite warehouse


def test_finite_warehouse_rejects_parts_and_conserves(paper: Scenario, layout: Layout) -> None:
    scenario = replace_in(paper, **{"arrivals.warehouse_capacity": 2, "agvs.primitive_mean_s": 2.0})
    result = simulate(
        scenario, dispatchers.make("nsf"), seed=4, horizon_s=1200, layout=layout, debug=True
    )
    plant = result.plant
    assert plant.parts_rejected > 0
    assert result.summary["parts_rejected"] == plant.parts_rejected
    assert_conserved(plant)
    assert plant.max_warehouse <= 2 * plant.n_types
    assert all(len(q) <= 2 for q in plant.warehouse)


def test_unbounded_warehouse_rejects_nothing(paper: Scenario, layout: Layout) -> None:
    plant = simulate(paper, dispatchers.make("nsf"), seed=4, horizon_s=600, layout=layout).plant
    assert plant.parts_rejected == 0


# --------------------------------------------------------------------------- machines


class MaterialOnly(TaskRule):
    """Delivers material but never collects assemblies, so every Pi fills up."""

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        material = [r for r in requests if r < plant.n_types]
        return material[0] if material else requests[0]

    def decide(self, agv: int) -> int:
        plant = self.plant
        assert plant is not None
        if not any(plant.request_since[r] >= 0.0 for r in range(plant.n_types)):
            return 0
        return super().decide(agv)


def test_machine_with_full_output_is_blocked(paper: Scenario, layout: Layout) -> None:
    plant = simulate(paper, MaterialOnly(), seed=3, horizon_s=1500, layout=layout, debug=True).plant
    assert plant.assemblies_delivered == 0
    cap = paper.machines.output_capacity
    for i in range(plant.n_types):
        # Pi full, the finished assembly held in the machine, Di full behind it.
        assert len(plant.output_buffer[i]) == cap
        assert plant.machine_state[i] == MachineState.BLOCKED
        assert plant.machine_item[i] is not None
        assert len(plant.input_buffer[i]) == paper.machines.input_capacity
    assert_conserved(plant)


def test_machine_time_covers_the_horizon(paper: Scenario, layout: Layout) -> None:
    plant = simulate(paper, dispatchers.make("hqf"), seed=3, horizon_s=900, layout=layout).plant
    for row in plant.machine_time:
        assert math.isclose(sum(row), 900.0)


# --------------------------------------------------------------------------- start locations


def test_empty_start_places_agvs_back_from_load(paper: Scenario, layout: Layout) -> None:
    scenario = replace_in(paper, **{"agvs.count": 3, "agvs.start": (), "agvs.zone_control": True})
    result = simulate(scenario, dispatchers.make("nsf"), seed=1, horizon_s=60, layout=layout)
    plant = result.plant
    assert len(plant.agv_location) == 3
    # The nodes just before Load on the warehouse's top edge, nearest first.
    assert default_starts(layout, 3) == [
        layout.index("x120y90"),
        layout.index("x125y90"),
        layout.index("x130y90"),
    ]


def test_start_heading_matches_an_incoming_edge(paper: Scenario, layout: Layout) -> None:
    plant = Plant(paper, layout, dispatchers.make("nsf"), seed=0)
    for loc, heading in zip(plant.agv_location, plant.agv_heading, strict=True):
        incoming = [h for (a, b), h in layout.edge_heading.items() if b == loc]
        assert heading in incoming
    # x100y60 is entered from x100y65, heading south.
    assert plant.agv_location[0] == layout.index("x100y60")
    assert plant.agv_heading[0] == 2


def test_layout_with_other_number_of_types_is_refused(layout: Layout) -> None:
    three = Scenario(
        arrivals=ArrivalConfig(part_mix=(0.5, 0.25, 0.25)),
        machines=MachineConfig(assembly_mean_s=(15.0, 24.0, 24.0)),
    )
    with pytest.raises(
        ScenarioError, match=r"arrivals\.part_mix has 3 part types but layout 'paper'"
    ):
        Plant(three, layout, dispatchers.make("nsf"), seed=0)


# --------------------------------------------------------------------------- property test

_NODE_IDS = load_layout("paper").node_ids


@st.composite
def small_scenarios(draw: st.DrawFn) -> Scenario:
    n = draw(st.integers(1, 4))
    starts = draw(st.lists(st.sampled_from(_NODE_IDS), min_size=n, max_size=n, unique=True))
    warehouse = draw(st.one_of(st.just(math.inf), st.integers(1, 4)))
    return replace_in(
        load_scenario("paper"),
        **{
            "agvs.count": n,
            "agvs.start": tuple(starts),
            "agvs.zone_control": draw(st.booleans()),
            "agvs.primitive_mean_s": draw(st.floats(0.001, 2.0)),
            "machines.input_capacity": draw(st.integers(1, 3)),
            "machines.output_capacity": draw(st.integers(1, 3)),
            "arrivals.warehouse_capacity": warehouse,
        },
    )


HORIZON = 300.0


@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    scenario=small_scenarios(),
    rule=st.sampled_from(RULES),
    seed=st.integers(0, 2**32 - 1),
)
def test_random_small_plants_keep_their_invariants(
    scenario: Scenario, rule: str, seed: int, layout: Layout
) -> None:
    result = simulate(
        scenario, dispatchers.make(rule), seed=seed, horizon_s=HORIZON, layout=layout, debug=True
    )
    plant = result.plant
    assert_conserved(plant)
    machines = scenario.machines
    assert max(plant.max_input) <= machines.input_capacity
    assert max(plant.max_output) <= machines.output_capacity
    assert all(len(q) <= scenario.arrivals.warehouse_capacity for q in plant.warehouse)
    assert sum(plant.failed_actions) == 0
    if scenario.arrivals.warehouse_capacity == math.inf:
        assert plant.parts_rejected == 0
    assert plant.assemblies_delivered <= delivery_bound(scenario, layout, HORIZON)


def delivery_bound(scenario: Scenario, layout: Layout, horizon: float) -> float:
    """Most assemblies a run of ``horizon`` seconds can deliver: the ceiling's two limits with
    a short run's slack.

    Machines and arrivals: per type, min(arrival rate, machine rate) * horizon, plus three
    standard deviations of the arrival count where arrivals bind, and two jobs (assembly-time
    noise, the job in progress) where the machine binds. The fleet: N * horizon seconds of
    work at the cheapest t_i, plus one missing empty leg per AGV at the end.
    """
    bound = ceiling(scenario, layout)
    arrival_rate = [p / scenario.arrivals.interarrival_mean_s for p in scenario.arrivals.part_mix]
    machines = 0.0
    for i, limit in enumerate(bound.rate_limit_per_min):
        expected = limit / 60.0 * horizon
        arrival_bound = arrival_rate[i] <= 1.0 / scenario.machines.assembly_mean_s[i]
        machines += expected + (3.0 * math.sqrt(expected) + 1.0 if arrival_bound else 2.0)
    fleet = scenario.agvs.count * (horizon / min(bound.fleet_seconds) + 2.0)
    return min(machines, fleet)


@pytest.mark.parametrize(
    ("settings", "key"),
    [
        ({"agvs.min_duration_s": 0.01}, "agvs.primitive_mean_s"),
        ({"agvs.min_duration_s": 0.01, "agvs.primitive_mean_s": 2.0}, None),
        ({"agvs.min_duration_s": 1.5, "agvs.primitive_mean_s": 2.0}, "agvs.idle_mean_s"),
        (
            {"agvs.min_duration_s": 20.0, "agvs.primitive_mean_s": 25.0, "agvs.idle_mean_s": 25.0},
            "machines.assembly_mean_s[0]",
        ),
    ],
)
def test_mean_below_the_truncation_point_is_refused(
    settings: dict[str, float], key: str | None, paper: Scenario, layout: Layout
) -> None:
    # Such a run would redraw nearly every duration and never advance.
    scenario = replace_in(paper, **settings)
    if key is None:
        Plant(scenario, layout, dispatchers.make("nsf"), seed=0)
        return
    with pytest.raises(ScenarioError, match=rf"{re.escape(key)} .* is below agvs\.min_duration_s"):
        Plant(scenario, layout, dispatchers.make("nsf"), seed=0)
