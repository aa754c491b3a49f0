"""The AGV learners under zone control: they make way instead of idling where another waits."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from dispatchers import make
from fms.actions import Primitive
from fms.layout import load_layout
from fms.plant import Plant
from fms.run import simulate
from fms.scenario import load_scenario, replace_in
from learners.agv_zones import MakeWay

IDLE = int(Primitive.IDLE)
LEARNERS = ("selfish-hrl", "coop-hrl", "com-coop-hrl", "coop-hrl-nav", "single-hrl", "flat-q")


class _Script:
    """AGV 0 idles; AGV 1 drives forward into it (zone control makes it wait there)."""

    level = "primitive"

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        self.plant = plant

    def decide(self, agv: int) -> int:
        return IDLE if agv == 0 else int(Primitive.FORWARD)


def _queued_plant() -> Plant:
    # x100y70 is the node after x100y75 on the warehouse's west side (southbound), where
    # AGV 1 starts heading south: its forward leads onto AGV 0.
    scenario = replace_in(
        load_scenario("paper-slow-zones"),
        **{"agvs.count": 2, "agvs.start": ("x100y70", "x100y75")},
    )
    return Plant(scenario, load_layout(scenario.layout), _Script(), seed=1)  # type: ignore[arg-type]


def _without_making_way(learner: Any) -> Any:
    """The learner as it would be without ``MakeWay``: the code before it, for comparison."""
    bind = learner.bind

    def bind_then_stay(plant: Plant, rng: np.random.Generator) -> None:
        bind(plant, rng)
        learner._make_way = None

    learner.bind = bind_then_stay
    return learner


def test_an_idle_on_an_awaited_node_becomes_the_move_off_it() -> None:
    plant = _queued_plant()
    layout = plant.layout
    ahead, behind = layout.index("x100y70"), layout.index("x100y75")
    plant.run(until=0.5)  # AGV 1 is waiting to enter AGV 0's node
    assert plant.awaited(ahead) and not plant.awaited(behind)
    assert plant.occupied(ahead) and plant.occupied(behind)
    make_way = MakeWay(plant)
    # x100y70 has one branch, forward (south) to x100y65, which is free.
    assert make_way(0, IDLE) == int(Primitive.FORWARD)
    assert make_way(1, IDLE) == IDLE  # nobody waits for AGV 1's node
    assert make_way(0, int(Primitive.UNLOAD)) == int(Primitive.UNLOAD)  # only idle yields


def test_nothing_is_awaited_or_occupied_without_zone_control() -> None:
    scenario = load_scenario("paper-slow")
    plant = Plant(scenario, load_layout(scenario.layout), _Script(), seed=1)  # type: ignore[arg-type]
    plant.run(until=0.5)
    assert not any(plant.awaited(n) or plant.occupied(n) for n in range(len(plant.layout.node_ids)))
    for name in LEARNERS:
        learner: Any = make(name)
        simulate(scenario, learner, seed=1, horizon_s=5.0)
        assert learner._make_way is None  # off: the decision loop is today's


def test_the_learners_gridlocked_without_making_way_and_deliver_with_it() -> None:
    # Seed 3 of paper-slow-zones: com-coop-hrl's AGVs queue behind one that carries a part
    # to a full Di and idles there; without making way nothing is delivered after the
    # first 10,000 s and the AGVs wait most of the time.
    scenario = load_scenario("paper-slow-zones")
    old = simulate(scenario, _without_making_way(make("com-coop-hrl")), seed=3, horizon_s=10_000)
    new = simulate(scenario, make("com-coop-hrl"), seed=3, horizon_s=10_000)
    assert old.plant.assemblies_delivered == 0
    assert old.summary["agv_time_shares"]["waiting"] > 0.5  # type: ignore[index]
    assert new.plant.assemblies_delivered >= 20
    assert new.summary["agv_time_shares"]["waiting"] < 0.02  # type: ignore[index]


@pytest.mark.parametrize("name", LEARNERS)
def test_every_learner_delivers_under_zone_control_and_no_two_agvs_share_a_node(name: str) -> None:
    # debug=True checks the plant's invariants after every event, "two AGVs share a
    # location under zone control" among them. The floors are about half the seeded values
    # (53-57, 22, 9, 5, 2); the code before MakeWay delivered 0 with the single-agent
    # learners, whose parked AGVs stand on the path from Load, and with com-coop-hrl.
    scenario = load_scenario("paper-slow-zones")
    result = simulate(scenario, make(name), seed=3, horizon_s=10_000, debug=True)
    floor = {"com-coop-hrl": 11, "single-hrl": 5, "flat-q": 3, "coop-hrl-nav": 1}.get(name, 25)
    assert result.plant.assemblies_delivered >= floor


@pytest.mark.parametrize(
    ("name", "horizon", "floor"),
    [
        ("selfish-hrl", 3_000, 7),
        ("coop-hrl", 3_000, 7),
        ("com-coop-hrl", 3_000, 5),
        ("coop-hrl-nav", 3_000, 7),
        # One learning AGV on a ring with eleven parked ones that make way as it comes.
        ("single-hrl", 20_000, 3),
        ("flat-q", 10_000, 1),
    ],
)
def test_learners_deliver_on_plant8_zones(name: str, horizon: float, floor: int) -> None:
    scenario = load_scenario("plant8-zones")
    result = simulate(scenario, make(name), seed=1, horizon_s=horizon, debug=True)
    assert result.plant.assemblies_delivered >= floor


def test_making_way_is_deterministic() -> None:
    scenario = load_scenario("paper-slow-zones")
    a = simulate(scenario, make("selfish-hrl"), seed=2, horizon_s=5_000)
    b = simulate(scenario, make("selfish-hrl"), seed=2, horizon_s=5_000)
    assert a.summary == b.summary and a.timeseries == b.timeseries


@pytest.mark.parametrize("name", ["paper-slow-zones", "plant8-zones"])
def test_no_circular_wait_fits_on_the_zoned_built_in_layouts(name: str) -> None:
    # docs/model.md section 9.9: a circular wait needs a waiting AGV on every node of a cycle
    # of guide path; the shortest cycle is longer than the fleet, so making way suffices.
    scenario = load_scenario(name)
    layout = load_layout(scenario.layout)
    successors = [{b for moves in per for b in moves if b >= 0} for per in layout.branch]
    girth = min(1 + layout.distance[b][a] for a, after in enumerate(successors) for b in after)
    assert girth == {"paper-slow-zones": 20, "plant8-zones": 24}[name]
    assert girth > scenario.agvs.count
