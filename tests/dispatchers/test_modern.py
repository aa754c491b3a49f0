"""Tests for dispatchers.modern and the decision interface they use: request notices
(``request_opened``) and ``Plant.divert``: who is sent, what a diversion keeps, seeded values."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from testkit import add_parts

from dispatchers import check_dispatcher, make
from dispatchers.modern import (
    ModifiedSTTF,
    MultiAttribute,
    NearestVehicleFirst,
    ReassigningSTTF,
)
from fms.actions import IDLE_TASK, deliver_material
from fms.control import ControllerError, Level
from fms.layout import Layout
from fms.plant import Plant
from fms.run import simulate
from fms.scenario import Scenario, load_scenario

LATER_RULES = ("nv-v0", "sttf-reassign-v0", "mod-sttf-v0", "multi-attribute-v0")



class Idler:
    """Idles every AGV; records the notices it gets (a controller with the hook)."""

    level = Level.TASK

    def __init__(self) -> None:
        self.plant: Plant | None = None
        self.heard: list[tuple[float, int, bool]] = []

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        self.plant = plant

    def decide(self, agv: int) -> int:
        return IDLE_TASK

    def request_opened(self, request: int) -> None:
        assert self.plant is not None
        self.heard.append((self.plant.now, request, self.plant.is_open(request + 1)))


class QuietIdler(Idler):
    """The same without the hook."""

    request_opened = None  # type: ignore[assignment]


@pytest.mark.parametrize("rule", LATER_RULES)
def test_each_later_rule_passes_check_dispatcher_on_a_busy_plant(rule: str) -> None:
    summary = check_dispatcher(lambda: make(rule), scenario="paper-slow", horizon_s=3000.0)
    assert summary["assemblies_delivered"] > 0


# Seeded values: seed 3, assemblies delivered and diversions (paper-slow: 5,000 s; paper:
# 2,000 s). MOD STTF differs from STTF-with-reassignment by the vehicles it relieves.
SEEDED = {
    ("paper-slow", "nv-v0"): (85, 4),
    ("paper-slow", "sttf-reassign-v0"): (125, 6),
    ("paper-slow", "mod-sttf-v0"): (126, 14),
    ("paper-slow", "multi-attribute-v0"): (122, 6),
    ("paper", "nv-v0"): (313, 639),
    ("paper", "mod-sttf-v0"): (313, 646),
}


@pytest.mark.parametrize(("scenario", "rule"), sorted(SEEDED))
def test_seeded_values(scenario: str, rule: str) -> None:
    horizon = 5000.0 if scenario == "paper-slow" else 2000.0
    result = simulate(load_scenario(scenario), make(rule), seed=3, horizon_s=horizon)
    delivered, diversions = SEEDED[(scenario, rule)]
    assert result.summary["assemblies_delivered"] == delivered
    assert result.plant.diversions == diversions
    assert make(rule).stats() == {"diversions": 0}  # unbound


def test_the_controller_hears_each_opening_once_after_the_event(
    paper: Scenario, layout: Layout
) -> None:
    idler = Idler()
    plant = Plant(paper, layout, idler, seed=1)
    plant.run(until=0.5)
    add_parts(plant, 2, 2)  # opens material request 2 (id 1) once
    add_parts(plant, 3, 1)
    assert idler.heard == []  # not inside the change: after it
    plant.run(until=0.6)
    assert idler.heard[:2] == [(0.5, 1, True), (0.5, 2, True)]


def test_a_controller_without_the_hook_queues_no_notice(paper: Scenario, layout: Layout) -> None:
    plant = Plant(paper, layout, QuietIdler(), seed=1)
    plant.run(until=100.0)
    assert plant._notify is None and plant._opened == []


def test_nv_sends_the_nearest_idle_agv_at_once(paper: Scenario, layout: Layout) -> None:
    rule = NearestVehicleFirst()
    plant = Plant(paper, layout, rule, seed=1)
    plant.run(until=0.5)  # every AGV idles: no part has arrived
    assert all(plant.divertible(k) for k in range(4))
    distances = [layout.distance[plant.agv_location[k]][plant.load_node] for k in range(4)]
    nearest = min(range(4), key=lambda k: (distances[k], k))
    add_parts(plant, 1, 1)
    plant.run(until=0.5)
    assert plant.agv_task[nearest] == deliver_material(1)
    assert [plant.agv_task[k] for k in range(4) if k != nearest] == [IDLE_TASK] * 3
    assert plant.diversions == 1
    assert not plant.is_open(deliver_material(1))  # claimed at once


def test_a_diverted_idle_agv_counts_its_idle_up_to_the_diversion(
    paper: Scenario, layout: Layout
) -> None:
    plant = Plant(paper, layout, Idler(), seed=1)
    plant.run(until=0.25)
    add_parts(plant, 1, 1)
    plant.divert(0, deliver_material(1))
    plant.run(until=0.25)
    assert plant.agv_time[0][3] == pytest.approx(0.25)  # AgvActivity.IDLE
    assert plant.agv_task[0] == deliver_material(1)


def test_divert_refuses_an_agv_that_cannot_be_diverted(paper: Scenario, layout: Layout) -> None:
    plant = Plant(paper, layout, Idler(), seed=1)
    plant.run(until=0.25)
    with pytest.raises(ControllerError, match=r"cannot be diverted to task 1 at t=0.250: its "):
        plant.divert(0, deliver_material(1))  # nothing is open
    add_parts(plant, 1, 1)
    plant.divert(0, deliver_material(1))
    with pytest.raises(ControllerError, match=r"^AGV 0 cannot be diverted at t=0.250: only"):
        plant.divert(0, None)  # already diverted


def test_a_moving_agv_diverted_finishes_its_move_then_takes_the_new_task(
    paper: Scenario, layout: Layout
) -> None:
    scenario = load_scenario("paper-slow")
    plant = Plant(scenario, layout, Idler(), seed=1, debug=True)
    plant.run(until=0.25)
    add_parts(plant, 1, 1)
    plant.divert(0, deliver_material(1))
    plant.run(until=1.0)  # on its way to Load, moving (2 s per move)
    assert plant.divertible(0) and plant.agv_action[0] in (0, 1, 2)
    start = plant.agv_location[0]
    ahead = plant.agv_next_node(0)
    assert ahead == layout.next_hop[start][plant.load_node] != start
    plant.divert(0, None)  # ask again at the next node
    assert plant.is_open(deliver_material(1))  # its claims are released at once
    plant.run(until=1.0)
    assert plant.agv_location[0] == start  # the move under way is not cut
    plant.run(until=3.0)
    assert plant.agv_location[0] == ahead and plant.agv_task[0] == IDLE_TASK
    plant.check_invariants()


def test_primitive_level_agvs_are_never_divertible(paper: Scenario, layout: Layout) -> None:
    plant = Plant(paper, layout, make("flat-q"), seed=1)
    plant.run(until=5.0)
    assert not any(plant.divertible(k) for k in range(4))


def test_reassignment_diverts_only_for_a_gain_of_min_gain_moves() -> None:
    scenario = load_scenario("paper-slow")
    gains: list[int] = []

    class Watching(ReassigningSTTF):
        def bind(self, plant: Plant, rng: np.random.Generator) -> None:
            super().bind(plant, rng)
            divert = plant.divert

            def watched(agv: int, task: int | None) -> None:
                if plant.agv_task[agv] != IDLE_TASK and task is not None:
                    node = plant.agv_next_node(agv)
                    old = plant.request_pickup_node(plant.agv_task[agv] - 1)
                    new = plant.request_pickup_node(task - 1)
                    gains.append(plant.distance(node, old) - plant.distance(node, new))
                divert(agv, task)

            self.plant = _Diverting(plant, watched)  # type: ignore[assignment]

    simulate(scenario, Watching(min_gain=2), seed=3, horizon_s=5000.0, debug=True)
    assert gains and min(gains) >= 2


def test_mod_sttf_relieves_a_farther_empty_vehicle() -> None:
    relieved: list[tuple[int, int]] = []

    class Watching(ModifiedSTTF):
        def bind(self, plant: Plant, rng: np.random.Generator) -> None:
            super().bind(plant, rng)
            divert = plant.divert

            def watched(agv: int, task: int | None) -> None:
                if task is None:
                    relieved.append((agv, plant.agv_task[agv]))
                divert(agv, task)

            self.plant = _Diverting(plant, watched)  # type: ignore[assignment]

    result = simulate(load_scenario("paper-slow"), Watching(), seed=3, horizon_s=5000.0)
    assert relieved and result.plant.diversions == 14
    assert all(task != IDLE_TASK for _, task in relieved)


def test_multi_attribute_weights_decide(paper: Scenario, layout: Layout) -> None:
    plant = Plant(paper, layout, Idler(), seed=1)
    plant.run(until=0.25)
    add_parts(plant, 1, 1)
    plant.output_buffer[1].extend([(0.0, 0.0)] * 3)  # P2 full: its machine is about to block
    plant.parts_arrived += 3
    plant._refresh_assembly(1)
    agv = 3
    requests = plant.open_requests()
    assert requests == [0, 5]
    near = min(
        requests,
        key=lambda r: plant.distance(plant.agv_location[agv], plant.request_pickup_node(r)),
    )
    only_distance = MultiAttribute(weights={"distance": 1.0, "urgency": 0.0, "age": 0.0})
    only_urgency = MultiAttribute(weights={"distance": 0.0, "urgency": 1.0, "age": 0.0})
    assert only_distance.choose(plant, agv, requests) == near
    # urgency: D1 is all free (1.0) and P2 all full (1.0): a tie, the oldest (lowest id) wins
    assert only_urgency.choose(plant, agv, requests) == 0


@pytest.mark.parametrize(
    ("factory", "kwargs", "message"),
    [
        (
            NearestVehicleFirst,
            {"vehicle_rule": "lifo"},
            "vehicle_rule 'lifo' is not one of fcfs, sttf",
        ),
        (ReassigningSTTF, {"min_gain": 0}, "min_gain must be an integer >= 1 (got 0)"),
        (
            MultiAttribute,
            {"weights": {"speed": 1.0}},
            "weights: unknown attribute 'speed' (allowed: distance, urgency, age)",
        ),
        (MultiAttribute, {"weights": {"age": -1}}, "weights.age must be a number >= 0 (got -1)"),
    ],
)
def test_bad_settings_are_refused_by_name(
    factory: Any, kwargs: dict[str, Any], message: str
) -> None:
    with pytest.raises(ValueError) as error:
        factory(**kwargs)
    assert str(error.value) == message


def test_the_docs_example_of_the_optional_interface_runs() -> None:
    from pathlib import Path

    page = (Path(__file__).resolve().parents[2] / "docs" / "dispatchers.md").read_text(
        encoding="utf-8"
    )
    start = page.index("class NearestIdleCalled")
    code = page[page.rindex("```python", 0, start) + len("```python") : page.index("```", start)]
    namespace: dict[str, Any] = {}
    exec(compile(code, "docs/dispatchers.md", "exec"), namespace)
    rule = namespace["NearestIdleCalled"]
    summary = check_dispatcher(rule, scenario="paper", horizon_s=600.0)
    assert summary["assemblies_delivered"] > 0
    result = simulate(load_scenario("paper"), rule(), seed=1, horizon_s=600.0)
    assert result.plant.diversions > 0


def test_multi_attribute_without_reassign_diverts_idle_agvs_only() -> None:
    diverted_tasks: list[int] = []

    class Watching(MultiAttribute):
        def bind(self, plant: Plant, rng: np.random.Generator) -> None:
            super().bind(plant, rng)
            divert = plant.divert

            def watched(agv: int, task: int | None) -> None:
                diverted_tasks.append(plant.agv_task[agv])
                divert(agv, task)

            self.plant = _Diverting(plant, watched)  # type: ignore[assignment]

    scenario = load_scenario("paper-breakdowns")
    simulate(scenario, Watching(reassign=False), seed=3, horizon_s=5000.0)
    assert diverted_tasks and set(diverted_tasks) == {IDLE_TASK}
    diverted_tasks.clear()
    simulate(scenario, Watching(), seed=3, horizon_s=5000.0)
    assert set(diverted_tasks) - {IDLE_TASK}  # with reassignment, AGVs on their way too


class _Diverting:
    """The plant as a rule sees it, with its ``divert`` replaced by ``watched``.

    A wrapper, not a method set on the plant: the plant is compiled (mypyc, setup.py) and
    has no per-instance attributes to patch."""

    def __init__(self, plant: Plant, watched: Any) -> None:
        self._plant = plant
        self.divert = watched

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)
