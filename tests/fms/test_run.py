"""Tests for fms.run: determinism, the Stepper at task level (same run as simulate) and at
primitive level (a scripted AGV, its rewards and failures), and how answers are checked."""

from __future__ import annotations

from typing import Any

import pytest

import dispatchers
from dispatchers.rules import NearestStationFirst
from fms.actions import EMPTY, Primitive, deliver_assembly, load_action
from fms.control import ControllerError, Level
from fms.layout import Layout
from fms.plant import Plant
from fms.run import Stepper, simulate
from fms.scenario import Scenario, load_scenario, replace_in

# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("rule", ["nsf", "random"])
def test_same_seed_gives_identical_results(rule: str, paper: Scenario, layout: Layout) -> None:
    a = simulate(paper, dispatchers.make(rule), seed=9, horizon_s=2000, layout=layout)
    b = simulate(paper, dispatchers.make(rule), seed=9, horizon_s=2000, layout=layout)
    assert a.summary == b.summary
    assert a.timeseries == b.timeseries
    assert a.plant.delivery_times == b.plant.delivery_times


def test_different_seed_gives_different_results(paper: Scenario, layout: Layout) -> None:
    a = simulate(paper, dispatchers.make("nsf"), seed=9, horizon_s=2000, layout=layout)
    b = simulate(paper, dispatchers.make("nsf"), seed=10, horizon_s=2000, layout=layout)
    assert a.summary != b.summary
    assert a.timeseries != b.timeseries
    assert a.plant.delivery_times != b.plant.delivery_times


def test_debug_mode_does_not_change_the_run(paper: Scenario, layout: Layout) -> None:
    fast = simulate(paper, dispatchers.make("fcfs"), seed=4, horizon_s=1200, layout=layout)
    slow = simulate(
        paper, dispatchers.make("fcfs"), seed=4, horizon_s=1200, layout=layout, debug=True
    )
    assert fast.summary == slow.summary
    assert fast.timeseries == slow.timeseries


def test_horizon_must_be_positive(paper: Scenario) -> None:
    with pytest.raises(ValueError, match="horizon must be a positive"):
        simulate(paper, dispatchers.make("nsf"), seed=1, horizon_s=0)
    with pytest.raises(ValueError, match="horizon must be a positive"):
        Stepper(paper, seed=1, horizon_s=-5, level=Level.TASK)


# Regression pins: computed once with this code (paper, seed 1, 5000 s). A change here means
# the model, a stream or a rule behaves differently; if that is intended, re-pin and give the
# changed behaviour a new dispatcher or scenario version.
PINNED = {
    # rule: (assemblies_delivered, primitive_actions, parts_arrived, assemblies_after_warmup)
    "nsf": (807, 96854, 1254, 654),
    "fcfs": (807, 97778, 1254, 654),
}


@pytest.mark.parametrize("rule", sorted(PINNED))
def test_pinned_seeded_values(rule: str, paper: Scenario, layout: Layout) -> None:
    s = simulate(paper, dispatchers.make(rule), seed=1, horizon_s=5000, layout=layout).summary
    got = (
        s["assemblies_delivered"],
        s["primitive_actions"],
        s["parts_arrived"],
        s["assemblies_after_warmup"],
    )
    assert got == PINNED[rule]
    assert s["throughput_per_min"] == pytest.approx(654 * 60 / 4000)  # 9.81 per minute


# --------------------------------------------------------------------------- task-level Stepper


def run_stepper_with_nsf(scenario: Scenario, seed: int, horizon: float, layout: Layout) -> Stepper:
    stepper = Stepper(scenario, seed=seed, horizon_s=horizon, level=Level.TASK, layout=layout)
    rule = NearestStationFirst()
    rule.bind(stepper.plant, stepper.plant.streams.dispatcher)
    while (agv := stepper.next_agent()) is not None:
        stepper.act(rule.decide(agv))
    return stepper


@pytest.mark.parametrize("seed", [1, 2])
def test_task_stepper_with_nsf_matches_simulate(seed: int, paper: Scenario, layout: Layout) -> None:
    stepped = run_stepper_with_nsf(paper, seed, 2000, layout).result()
    direct = simulate(paper, dispatchers.make("nsf"), seed=seed, horizon_s=2000, layout=layout)
    for key in ("assemblies_delivered", "parts_arrived", "primitive_actions", "throughput_per_min"):
        assert stepped.summary[key] == direct.summary[key], key
    assert stepped.summary == direct.summary
    assert stepped.timeseries == direct.timeseries
    assert stepped.plant.delivery_times == direct.plant.delivery_times


def test_task_stepper_matches_simulate_on_slow_plant(layout: Layout) -> None:
    slow = load_scenario("paper-slow")
    stepped = run_stepper_with_nsf(slow, 3, 1500, layout).result()
    direct = simulate(slow, dispatchers.make("nsf"), seed=3, horizon_s=1500, layout=layout)
    assert stepped.summary == direct.summary
    assert direct.plant.assemblies_delivered > 0


def test_stepper_past_the_horizon(paper: Scenario, layout: Layout) -> None:
    stepper = run_stepper_with_nsf(paper, 1, 300, layout)
    assert stepper.plant.now == 300
    assert stepper.next_agent() is None  # asking again is harmless
    assert stepper.plant.now == 300
    with pytest.raises(RuntimeError, match="no AGV is awaiting a decision"):
        stepper.act(0)
    assert stepper.result().summary["horizon_s"] == 300


def test_stepper_act_before_next_agent_fails(paper: Scenario) -> None:
    stepper = Stepper(paper, seed=1, horizon_s=10, level=Level.TASK)
    with pytest.raises(RuntimeError, match="call next_agent"):
        stepper.act(0)


def test_stepper_rejects_out_of_range_task(paper: Scenario) -> None:
    one = replace_in(paper, **{"agvs.count": 1, "agvs.start": ("x100y60",)})
    stepper = Stepper(one, seed=1, horizon_s=10, level=Level.TASK)
    assert stepper.next_agent() == 0
    with pytest.raises(ControllerError, match=r"task-level action is an int in 0\.\.8"):
        stepper.act(9)
        stepper.next_agent()


# --------------------------------------------------------------------------- primitive level


class ScriptedAgv:
    """Drives the only AGV of a primitive-level Stepper and records every reward."""

    def __init__(self, scenario: Scenario, layout: Layout) -> None:
        self.stepper = Stepper(
            scenario, seed=1, horizon_s=600, level=Level.PRIMITIVE, layout=layout, debug=True
        )
        self.plant: Plant = self.stepper.plant
        self.layout = layout
        self.rewards: list[float] = []
        assert self.stepper.next_agent() == 0

    @property
    def location(self) -> int:
        return self.plant.agv_location[0]

    def do(self, action: int) -> float:
        """Carry out one primitive action; return its reward."""
        self.stepper.act(action)
        assert self.stepper.next_agent() == 0, "ran out of horizon"
        reward = self.plant.last_reward[0]
        self.rewards.append(reward)
        return reward

    def drive_to(self, target: int) -> int:
        """Shortest path to ``target`` with left/forward/right; return the number of moves."""
        moves = 0
        while self.location != target:
            nxt = self.layout.next_hop[self.location][target]
            turn = self.layout.turn_to(self.location, self.plant.agv_heading[0], nxt)
            assert self.do(int(turn)) == -1.0
            assert self.location == nxt
            moves += 1
        return moves

    def idle_until(self, ready: object) -> None:
        while not ready():  # type: ignore[operator]
            assert self.do(Primitive.IDLE) == -1.0


def test_primitive_stepper_scripted_delivery(paper: Scenario, layout: Layout) -> None:
    one = replace_in(paper, **{"agvs.count": 1, "agvs.start": ("x100y60",)})
    agv = ScriptedAgv(one, layout)
    plant = agv.plant
    start = agv.location

    # A move with no branch fails without moving: from x100y60 (entered heading south) the
    # only way on is west, a right turn; forward and left lead nowhere.
    assert layout.branch[start][plant.agv_heading[0]][Primitive.FORWARD] == -1
    assert agv.do(Primitive.FORWARD) == -1.0
    assert agv.location == start
    assert plant.failed_actions[0] == 1

    # To the Load point by the shortest path (37 moves).
    assert agv.drive_to(plant.load_node) == layout.distance[start][plant.load_node] == 37

    # Illegal here: unloading while empty.
    assert agv.do(Primitive.UNLOAD) == -5.0
    assert plant.failed_actions[0] == 2

    # Load part 1 once the warehouse holds one.
    agv.idle_until(lambda: len(plant.warehouse[0]) > 0)
    parts_before = len(plant.warehouse[0])
    assert agv.do(load_action(1)) == 20.0
    assert plant.agv_load[0] == 1
    assert len(plant.warehouse[0]) == parts_before - 1
    # Illegal: loading while loaded, and unloading part 1 anywhere but at D1.
    assert agv.do(load_action(1)) == -5.0
    assert agv.do(Primitive.UNLOAD) == -5.0
    assert plant.agv_load[0] == 1

    # To D1 and put it down: the buffer level goes up; M1 takes the part as the AGV drives on.
    assert agv.drive_to(plant.drop_nodes[0]) == 22
    assert len(plant.input_buffer[0]) == 0
    assert agv.do(Primitive.UNLOAD) == 20.0
    assert plant.agv_load[0] == EMPTY
    assert len(plant.input_buffer[0]) == 1
    assert agv.drive_to(plant.load_node) == 44
    assert len(plant.input_buffer[0]) == 0
    assert plant.machine_item[0] is not None

    # A second part 1 waits in D1 while M1 is busy.
    agv.idle_until(lambda: len(plant.warehouse[0]) > 0)
    assert agv.do(load_action(1)) == 20.0
    agv.drive_to(plant.drop_nodes[0])
    assert plant.machine_item[0] is not None  # still assembling (15 s)
    assert agv.do(Primitive.UNLOAD) == 20.0
    assert agv.do(Primitive.IDLE) == -1.0
    assert len(plant.input_buffer[0]) == 1

    # Collect the first assembly at P1 and unload it at Unload: one unit of throughput.
    assert agv.drive_to(plant.pick_nodes[0]) == 2
    assert agv.do(load_action(2)) == -5.0  # P1 holds assemblies of type 1 only
    agv.idle_until(lambda: len(plant.output_buffer[0]) > 0)
    assert agv.do(load_action(1)) == 20.0
    assert plant.agv_load[0] == plant.n_types + 1
    agv.drive_to(plant.unload_node)
    assert agv.do(Primitive.UNLOAD) == 20.0
    assert plant.assemblies_delivered == 1
    assert plant.delivery_times == [plant.now]

    # Every reward was recorded and counted; the failures were the five illegal actions.
    assert plant.reward_total[0] == pytest.approx(sum(agv.rewards))
    assert plant.primitive_actions[0] == len(agv.rewards)
    assert plant.failed_actions[0] == 5
    assert agv.rewards.count(20.0) == 6
    assert agv.rewards.count(-5.0) == 4
    plant.check_invariants()


def test_primitive_stepper_rejects_task_codes_out_of_range(paper: Scenario) -> None:
    one = replace_in(paper, **{"agvs.count": 1, "agvs.start": ("x100y60",)})
    stepper = Stepper(one, seed=1, horizon_s=10, level=Level.PRIMITIVE)
    assert stepper.next_agent() == 0
    with pytest.raises(ControllerError, match=r"primitive-level action is an int in 0\.\.8"):
        stepper.act(9)
        stepper.next_agent()


# --------------------------------------------------------------------------- answer types


class Constant:
    """A controller that always gives the same answer."""

    def __init__(self, answer: object, level: Level) -> None:
        self.answer = answer
        self.level = level

    def bind(self, plant: Plant, rng: object) -> None:
        pass

    def decide(self, agv: int) -> Any:
        return self.answer


def test_int_enum_answers_are_actions(paper: Scenario, layout: Layout) -> None:
    # fms.actions.Primitive is the public vocabulary, so its members are valid answers.
    result = simulate(
        paper, Constant(Primitive.IDLE, Level.PRIMITIVE), seed=1, horizon_s=20, layout=layout
    )
    assert sum(result.plant.primitive_actions) > 4 * 15
    assert sum(result.plant.failed_actions) == 0
    stepper = Stepper(paper, seed=1, horizon_s=20, level=Level.PRIMITIVE, layout=layout)
    while stepper.next_agent() is not None:
        stepper.act(Primitive.IDLE)
    assert stepper.result().summary == result.summary


@pytest.mark.parametrize("answer", [True, 1.0, "1", None])
def test_non_int_answers_are_refused(answer: object, paper: Scenario, layout: Layout) -> None:
    with pytest.raises(ControllerError, match="answered"):
        simulate(paper, Constant(answer, Level.TASK), seed=1, horizon_s=5, layout=layout)


def test_task_answers_reserve_what_they_serve(paper: Scenario, layout: Layout) -> None:
    # Drive DA1 by hand: once P1 holds an assembly, the AGV that chose DA1 holds the claim.
    stepper = Stepper(paper, seed=1, horizon_s=600, level=Level.TASK, layout=layout)
    plant = stepper.plant
    rule = NearestStationFirst()
    rule.bind(plant, plant.streams.dispatcher)
    task = deliver_assembly(1, plant.n_types)
    while (agv := stepper.next_agent()) is not None:
        if plant.is_open(task):
            claimed = plant.output_claimed[0]
            stepper.act(task)
            assert plant.output_claimed[0] == claimed + 1
            assert plant.agv_task[agv] == task
            # Still open only if P1 holds an assembly nobody has claimed yet.
            assert plant.is_open(task) == (len(plant.output_buffer[0]) > claimed + 1)
            return
        stepper.act(rule.decide(agv))
    pytest.fail("no assembly reached P1")
