"""Tests for dispatchers.rules: each rule's choice on hand-built plant states, tie-breaks, and
the reservations that keep two AGVs from serving the same request."""

from __future__ import annotations

import numpy as np
import pytest
import simpy
from testkit import add_assemblies, add_parts

import dispatchers
from dispatchers.base import REQUEST_AGES, TaskRule
from dispatchers.rules import (
    FirstComeFirstServe,
    HighestQueueFirst,
    MinimumRemainingQueueSpace,
    NearestStationFirst,
    RandomWorkCentre,
)
from fms.actions import IDLE_TASK, deliver_assembly, deliver_material
from fms.control import Level
from fms.layout import Layout
from fms.plant import Plant
from fms.run import Stepper, simulate
from fms.scenario import Scenario, replace_in

N = 4



def material(part_type: int) -> int:
    """Request id of the material request for ``part_type``."""
    return part_type - 1


def assembly(part_type: int) -> int:
    """Request id of the assembly request at P``part_type``."""
    return N + part_type - 1


def plant_with(rule: TaskRule, layout: Layout, scenario: Scenario) -> Plant:
    """A plant bound to ``rule`` that has not started: its state is what the test sets."""
    return Plant(scenario, layout, rule, seed=0)


def test_no_open_request_means_idle(paper: Scenario, layout: Layout) -> None:
    for name in ("fcfs", "hqf", "nsf", "mroqs", "random"):
        rule = dispatchers.make(name)
        plant = plant_with(rule, layout, paper)  # type: ignore[arg-type]
        assert plant.open_requests() == []
        assert rule.decide(0) == IDLE_TASK


def test_request_opens_and_closes_with_the_buffers(paper: Scenario, layout: Layout) -> None:
    plant = plant_with(FirstComeFirstServe(), layout, paper)
    add_parts(plant, 2, 1)
    assert plant.open_requests() == [material(2)]
    # D2 full: no slot, so the material request closes though a part waits.
    plant.input_buffer[1].extend([(0.0, 0.0)] * 3)
    plant.parts_arrived += 3
    plant._refresh_material(1)
    assert plant.open_requests() == []
    add_assemblies(plant, 3, 1)
    assert plant.open_requests() == [assembly(3)]
    assert plant.request_pickup_node(assembly(3)) == plant.pick_nodes[2]
    assert plant.request_pickup_node(material(2)) == plant.load_node
    plant.check_invariants()


# --------------------------------------------------------------------------- FCFS


def test_fcfs_picks_the_oldest_request(paper: Scenario, layout: Layout) -> None:
    rule = FirstComeFirstServe()
    plant = plant_with(rule, layout, paper)
    add_parts(plant, 1, 2)
    add_assemblies(plant, 2, 1)
    add_assemblies(plant, 4, 3)
    since = plant.request_since
    since[material(1)], since[assembly(2)], since[assembly(4)] = 5.0, 2.0, 9.0
    assert rule.decide(0) == deliver_assembly(2, N)
    since[assembly(2)] = 7.0
    assert rule.decide(0) == deliver_material(1)
    # A tie goes to the lowest request id.
    since[assembly(4)] = 5.0
    assert rule.decide(0) == deliver_material(1)


# --------------------------------------------------------------------------- HQF


def test_hqf_picks_the_longest_queue(paper: Scenario, layout: Layout) -> None:
    rule = HighestQueueFirst()
    plant = plant_with(rule, layout, paper)
    add_parts(plant, 1, 1)
    add_parts(plant, 2, 3)
    add_assemblies(plant, 3, 2)
    assert rule.decide(0) == deliver_material(2)
    # Claimed parts are not in the queue any more: 3 - 2 = 1 against P3's 2.
    plant.warehouse_claimed[1] = 2
    plant._refresh_material(1)
    assert plant.request_queue_length(material(2)) == 1
    assert rule.decide(0) == deliver_assembly(3, N)
    # Equal queues: the older request, then the lower id.
    add_assemblies(plant, 4, 2)
    since = plant.request_since
    since[assembly(3)], since[assembly(4)] = 4.0, 1.0
    assert rule.decide(0) == deliver_assembly(4, N)
    since[assembly(4)] = 4.0
    assert rule.decide(0) == deliver_assembly(3, N)


# --------------------------------------------------------------------------- NSF


def test_nsf_picks_the_nearest_pickup_from_every_node(paper: Scenario, layout: Layout) -> None:
    rule = NearestStationFirst()
    plant = plant_with(rule, layout, paper)
    add_parts(plant, 1, 1)
    add_assemblies(plant, 1, 1)
    add_assemblies(plant, 3, 1)
    add_assemblies(plant, 4, 1)
    open_requests = plant.open_requests()
    assert open_requests == [material(1), assembly(1), assembly(3), assembly(4)]
    pickup = {
        material(1): layout.stations["Load"],
        assembly(1): layout.stations["P1"],
        assembly(3): layout.stations["P3"],
        assembly(4): layout.stations["P4"],
    }
    for node in range(len(layout.node_ids)):
        plant.agv_location[1] = node
        task = rule.decide(1)
        chosen = task - 1
        nearest = min(layout.distance[node][pickup[r]] for r in open_requests)
        assert layout.distance[node][pickup[chosen]] == nearest, layout.node_ids[node]
        # Of the equally near, the lowest id (all opened at t = 0).
        assert chosen == min(
            r for r in open_requests if layout.distance[node][pickup[r]] == nearest
        )


def test_nsf_examples(paper: Scenario, layout: Layout) -> None:
    rule = NearestStationFirst()
    plant = plant_with(rule, layout, paper)
    add_parts(plant, 2, 1)
    add_assemblies(plant, 2, 1)
    plant.agv_location[0] = layout.stations["D2"]  # P2 is 2 moves on, Load 48
    assert rule.decide(0) == deliver_assembly(2, N)
    plant.agv_location[0] = layout.stations["Unload"]  # Load is 22 moves on, P2 50
    assert rule.decide(0) == deliver_material(2)


# --------------------------------------------------------------------------- MROQS


def test_mroqs_picks_the_least_room(paper: Scenario, layout: Layout) -> None:
    rule = MinimumRemainingQueueSpace()
    plant = plant_with(rule, layout, paper)
    add_parts(plant, 1, 50)
    add_assemblies(plant, 1, 1)
    add_assemblies(plant, 3, 2)
    # An unbounded warehouse always has room: assembly requests first, fullest Pi first.
    assert plant.request_queue_room(material(1)) == float("inf")
    assert plant.request_queue_room(assembly(3)) == 1
    assert rule.decide(0) == deliver_assembly(3, N)


def test_mroqs_with_a_finite_warehouse(paper: Scenario, layout: Layout) -> None:
    rule = MinimumRemainingQueueSpace()
    scenario = replace_in(paper, **{"arrivals.warehouse_capacity": 3})
    plant = plant_with(rule, layout, scenario)
    add_parts(plant, 2, 3)  # room 0
    add_assemblies(plant, 3, 2)  # room 1
    assert rule.decide(0) == deliver_material(2)
    plant.warehouse[1].popleft()
    plant.parts_arrived -= 1
    plant._refresh_material(1)  # room 1 each: the older, then the lower id
    assert rule.decide(0) == deliver_material(2)
    plant.request_since[material(2)] = 1.0
    assert rule.decide(0) == deliver_assembly(3, N)


# --------------------------------------------------------------------------- RW


def rw_choices(paper: Scenario, layout: Layout, rng: np.random.Generator) -> list[int]:
    rule = RandomWorkCentre()
    plant = plant_with(rule, layout, paper)
    rule.bind(plant, rng)
    add_parts(plant, 1, 1)
    add_parts(plant, 4, 1)
    add_assemblies(plant, 2, 1)
    return [rule.decide(0) for _ in range(200)]


def test_rw_draws_from_its_stream(paper: Scenario, layout: Layout) -> None:
    a = rw_choices(paper, layout, np.random.default_rng(5))
    b = rw_choices(paper, layout, np.random.default_rng(5))
    c = rw_choices(paper, layout, np.random.default_rng(6))
    assert a == b
    assert a != c
    allowed = {deliver_material(1), deliver_material(4), deliver_assembly(2, N)}
    assert set(a) == allowed
    # Uniform over the three: each about a third of 200.
    assert all(40 <= a.count(t) <= 95 for t in allowed)
    # The same draws as the generator's own.
    expected = np.random.default_rng(5).integers(3, size=200)
    order = sorted(allowed)
    assert a == [order[int(j)] for j in expected]


def test_rw_bound_by_the_plant_uses_the_dispatcher_stream(paper: Scenario, layout: Layout) -> None:
    rule = RandomWorkCentre()
    plant = plant_with(rule, layout, paper)
    assert rule.rng is plant.streams.dispatcher


# --------------------------------------------------------------------------- reservations


def two_agv_stepper(paper: Scenario, layout: Layout) -> Stepper:
    two = replace_in(paper, **{"agvs.count": 2, "agvs.start": ("x100y60", "x100y70")})
    return Stepper(two, seed=1, horizon_s=100, level=Level.TASK, layout=layout, debug=True)


@pytest.mark.parametrize(
    "rule_class", [FirstComeFirstServe, NearestStationFirst, HighestQueueFirst]
)
def test_one_assembly_goes_to_one_agv(
    rule_class: type[TaskRule], paper: Scenario, layout: Layout
) -> None:
    stepper = two_agv_stepper(paper, layout)
    plant = stepper.plant
    add_assemblies(plant, 1, 1)
    rule = rule_class()
    rule.bind(plant, plant.streams.dispatcher)
    # Both AGVs decide at t = 0: the first takes DA1 and claims the assembly ...
    first = stepper.next_agent()
    assert first == 0 and plant.now == 0.0
    stepper.act(rule.decide(first))
    assert plant.agv_task[0] == deliver_assembly(1, N)
    assert plant.output_claimed[0] == 1
    assert plant.open_requests() == []
    # ... so the second, deciding at the same instant, finds nothing to do.
    second = stepper.next_agent()
    assert second == 1 and plant.now == 0.0
    assert rule.decide(second) == IDLE_TASK
    stepper.act(IDLE_TASK)
    while (agv := stepper.next_agent()) is not None:
        stepper.act(rule.decide(agv))
    # AGV 0 delivered it within a second (1 ms moves); nobody failed to pick it.
    assert plant.delivery_times[0] < 1.0
    assert sum(plant.failed_actions) == 0


def test_one_free_slot_goes_to_one_agv(paper: Scenario, layout: Layout) -> None:
    stepper = two_agv_stepper(paper, layout)
    plant = stepper.plant
    add_parts(plant, 1, 2)
    # D1 holds three parts; M1 takes one when it starts, leaving one free slot.
    plant.input_buffer[0].extend([(0.0, 0.0)] * 3)
    plant.parts_arrived += 3
    rule = NearestStationFirst()
    rule.bind(plant, plant.streams.dispatcher)
    assert stepper.next_agent() == 0
    assert len(plant.input_buffer[0]) == 2
    assert plant.open_requests() == [material(1)]
    stepper.act(rule.decide(0))
    assert plant.agv_task[0] == deliver_material(1)
    assert plant.input_reserved[0] == 1 and plant.warehouse_claimed[0] == 1
    # A part waits unclaimed, but D1 has no unreserved slot: the request is closed.
    assert plant.open_requests() == []
    assert stepper.next_agent() == 1
    assert rule.decide(1) == IDLE_TASK


def test_rules_never_share_a_claim_in_a_full_run(paper: Scenario, layout: Layout) -> None:
    class Watching(NearestStationFirst):
        def decide(self, agv: int) -> int:
            plant = self.plant
            assert plant is not None
            task = super().decide(agv)
            if task != IDLE_TASK:
                assert plant.is_open(task)
            # Claims never exceed what they claim.
            for i in range(N):
                assert plant.output_claimed[i] <= len(plant.output_buffer[i])
                assert plant.warehouse_claimed[i] <= len(plant.warehouse[i])
                assert len(plant.input_buffer[i]) + plant.input_reserved[i] <= 3
            return task

    result = simulate(paper, Watching(), seed=2, horizon_s=900, layout=layout)
    assert result.plant.assemblies_delivered > 100
    assert sum(result.plant.failed_actions) == 0


# --------------------------------------------------------------------------- check_room


def test_without_the_room_check_material_goes_to_a_full_di(paper: Scenario, layout: Layout) -> None:
    rule = FirstComeFirstServe(check_room=False)
    plant = plant_with(rule, layout, paper)
    add_parts(plant, 2, 1)
    plant.input_buffer[1].extend([(0.0, 0.0)] * 3)
    plant.parts_arrived += 3
    plant._refresh_material(1)
    assert plant.open_requests() == []  # the plant's request is closed: D2 is full
    assert rule.decide(0) == deliver_material(2)
    # Dated from the part's arrival, so FCFS ranks it by age like any other request.
    assert rule.request_times[material(2)] == 0.0
    # Another AGV already on its way for the only part 2: nothing left for this one.
    plant.agv_task[1] = deliver_material(2)
    assert rule.decide(0) == IDLE_TASK


def test_without_the_room_check_a_vehicle_waits_at_a_full_di(
    paper: Scenario, layout: Layout
) -> None:
    rule = NearestStationFirst(check_room=False)
    plant = plant_with(rule, layout, paper)
    plant.agv_load[0] = 3  # carrying part 3, its put at D3 just failed
    plant.agv_location[0] = plant.drop_nodes[2]
    plant.input_buffer[2].extend([(0.0, 0.0)] * 3)
    add_assemblies(plant, 1, 1)  # an open request it must not take while loaded
    assert rule.decide(0) == IDLE_TASK
    plant.input_buffer[2].popleft()
    assert rule.decide(0) == deliver_material(3)  # a slot: put it down (no travel)


@pytest.mark.parametrize("name", ["fcfs", "hqf", "nsf", "mroqs", "random"])
def test_every_rule_without_the_room_check_keeps_the_invariants_and_is_deterministic(
    name: str, paper: Scenario, layout: Layout
) -> None:
    # check_dispatcher refuses a task whose request is closed, which is this setting's point;
    # the plant's invariants are checked after every event instead (debug).
    runs = [
        simulate(
            paper,
            dispatchers.make(name, check_room=False),
            seed=7,
            horizon_s=900,
            layout=layout,
            debug=True,
        )
        for _ in range(2)
    ]
    assert runs[0].summary == runs[1].summary
    assert runs[0].plant.assemblies_delivered > 0


def test_without_the_room_check_fcfs_locks_the_shop_and_nsf_does_not(
    paper: Scenario, layout: Layout
) -> None:
    # Pinned seeded values (paper, seed 1, 3,000 s): every AGV ends up waiting at a full Di
    # under FCFS while the Pi fill and block the machines (Egbelu and Tanchoco's locking);
    # NSF keeps picking assemblies up and goes on. With the check both are near the ceiling.
    delivered = {}
    for name in ("fcfs", "nsf"):
        for check in (True, False):
            rule = dispatchers.make(name, check_room=check)
            result = simulate(paper, rule, seed=1, horizon_s=3000, layout=layout)
            delivered[name, check] = result.plant.assemblies_delivered
            if (name, check) == ("fcfs", False):
                locked = result.plant
    assert delivered == {
        ("fcfs", True): 478,
        ("fcfs", False): 12,
        ("nsf", True): 478,
        ("nsf", False): 281,
    }
    # The lock: each AGV holds a part at its full Di, whose machine is blocked by a full Pi.
    for k, load in enumerate(locked.agv_load):
        assert 1 <= load <= N
        assert locked.agv_location[k] == locked.drop_nodes[load - 1]
        assert len(locked.input_buffer[load - 1]) == 3
        assert len(locked.output_buffer[load - 1]) == 3


# --------------------------------------------------------------------------- request_age


def at(plant: Plant, t: float) -> None:
    """Move the clock of a plant that has not started to ``t`` without running its AGVs."""
    plant.env = simpy.Environment(initial_time=t)


def test_a_claim_restarts_the_request_s_time_under_request_age_claim(
    paper: Scenario, layout: Layout
) -> None:
    rule = FirstComeFirstServe(check_room=False, request_age="claim")
    plant = plant_with(rule, layout, paper)
    add_parts(plant, 2, 3)  # three parts 2 since t = 0
    at(plant, 4.0)
    add_parts(plant, 3, 1)  # one part 3 since t = 4
    at(plant, 5.0)
    assert rule.decide(0) == deliver_material(2)  # the oldest call
    assert rule.request_times[material(2)] == 0.0
    plant.agv_task[0] = deliver_material(2)
    at(plant, 6.0)
    # Part 2's call was met at t = 5 and stamped anew: part 3's, from t = 4, is older now.
    assert rule.decide(1) == deliver_material(3)
    assert rule.request_times[material(2)] == 5.0
    # The default dates material 2 from its oldest part not yet fetched (t = 0): it stays first.
    oldest = FirstComeFirstServe(check_room=False)
    oldest.bind(plant, np.random.default_rng(0))
    assert oldest.decide(1) == deliver_material(2)
    assert oldest.request_times[material(2)] == 0.0


def test_with_the_room_check_a_claim_restarts_the_plant_s_time_too(
    paper: Scenario, layout: Layout
) -> None:
    rule = FirstComeFirstServe(request_age="claim")
    plant = plant_with(rule, layout, paper)
    add_assemblies(plant, 1, 2)  # P1 opens at t = 0 with two assemblies
    at(plant, 1.0)
    add_parts(plant, 4, 1)  # material 4 opens at t = 1
    at(plant, 2.0)
    assert rule.decide(0) == deliver_assembly(1, N)
    plant.declare_task(0, deliver_assembly(1, N))  # one of two claimed: P1 stays open
    assert plant.request_since[assembly(1)] == 0.0
    assert rule.decide(1) == deliver_material(4)  # P1's call restamped at t = 2, after M4's
    assert rule.request_times[assembly(1)] == 2.0
    # The default keeps the plant's time: P1 again.
    default = FirstComeFirstServe()
    default.bind(plant, np.random.default_rng(0))
    assert default.decide(1) == deliver_assembly(1, N)


def test_the_request_age_decides_whether_fcfs_locks_the_shop(
    paper: Scenario, layout: Layout
) -> None:
    # Pinned seeded values (paper, seed 1, 3,000 s, assemblies delivered). Without the room
    # check, FCFS and HQF lock the shop when a request dates from its oldest part; restarted
    # at each claim, FCFS serves the types in turn and goes on, as NSF does (HQF ranks by
    # queue length first and still locks). With the check every rule stays near the ceiling.
    delivered = {}
    for name in ("fcfs", "hqf", "nsf"):
        for age in REQUEST_AGES:
            for check in (True, False):
                rule = dispatchers.make(name, check_room=check, request_age=age)
                result = simulate(paper, rule, seed=1, horizon_s=3000, layout=layout)
                delivered[name, age, check] = result.plant.assemblies_delivered
    assert delivered == {
        ("fcfs", "oldest-part", True): 478,
        ("fcfs", "oldest-part", False): 12,
        ("fcfs", "claim", True): 478,
        ("fcfs", "claim", False): 392,
        ("hqf", "oldest-part", True): 478,
        ("hqf", "oldest-part", False): 10,
        ("hqf", "claim", True): 478,
        ("hqf", "claim", False): 11,
        ("nsf", "oldest-part", True): 478,
        ("nsf", "oldest-part", False): 281,
        ("nsf", "claim", True): 478,
        ("nsf", "claim", False): 406,
    }


def test_the_default_request_age_is_today_s_rule_bit_for_bit(
    paper: Scenario, layout: Layout
) -> None:
    for check in (True, False):
        runs = [
            simulate(paper, rule, seed=3, horizon_s=900, layout=layout).summary
            for rule in (
                NearestStationFirst(check_room=check),
                NearestStationFirst(check_room=check, request_age="oldest-part"),
            )
        ]
        assert runs[0] == runs[1]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"check_room": "false"}, "check_room must be true or false (got 'false')"),
        ({"check_room": 0}, "check_room must be true or false (got 0)"),
        (
            {"request_age": "call"},
            "request_age must be one of 'oldest-part', 'claim' (got 'call')",
        ),
        ({"request_age": 1}, "request_age must be one of 'oldest-part', 'claim' (got 1)"),
    ],
)
@pytest.mark.parametrize("name", ["fcfs", "hqf", "nsf", "mroqs", "random"])
def test_the_rule_settings_are_type_checked(
    name: str, kwargs: dict[str, object], message: str
) -> None:
    with pytest.raises(ValueError) as error:
        dispatchers.make(name, **kwargs)
    assert str(error.value) == message
