"""The trash task's learners: the Figure 1 graph, its value counts, and what learning does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from learners.maxq import Settings
from testbeds import load_scenario
from testbeds.trash import TESTBED
from testbeds.trash.graph import PAPER_COUNTS, build_graph, value_counts
from testbeds.trash.learners import TrashFlatQ, TrashHRL, flat_options
from testbeds.trash.world import N_VIEWS, PAPER_STARTS, SINGLE_START, Action, TrashWorld


def _names(world: TrashWorld, **kwargs: bool) -> dict[str, list[str]]:
    graph = build_graph(world, **kwargs).graph
    return {
        task.name: [graph.subtasks[c].name for c in task.children]
        for task in graph.subtasks
        if not task.primitive
    }


def test_the_graph_is_figure_1s() -> None:
    names = _names(TrashWorld())
    assert names["Root"] == ["CollectT1", "CollectT2"]
    assert names["CollectT1"] == ["NavT1", "pick", "NavDump", "put"]
    assert names["CollectT2"] == ["NavT2", "pick", "NavDump", "put"]
    moves = [
        "find-wall-n", "find-wall-e", "find-wall-s", "find-wall-w", "align-left",
        "align-right", "follow-wall", "exit-door", "enter-door", "corridor-north",
        "corridor-south", "corridor-move",
    ]  # fmt: skip
    assert names["NavT1"] == names["NavT2"] == names["NavDump"] == moves


def test_cooperative_root_keys_on_what_the_other_robot_collects() -> None:
    graph = build_graph(TrashWorld(), cooperative_root=True).graph
    # U_root = {CollectT1, CollectT2}: the joint context of Root's values.
    assert graph.joint_values == {0: {1: 0, 2: 1}}


def test_the_value_counts_beside_the_papers() -> None:
    world = TrashWorld()
    single = value_counts(build_graph(world).graph)
    coop = value_counts(build_graph(world, cooperative_root=True).graph, 2)
    com = value_counts(build_graph(world, cooperative_root=True).graph, 2, communication=True)
    # V: 12 moves x 124 locations + pick + put; C: Root 9 x 2, CollectTk 372 x 4 each,
    # NavX 124 x 12 each. Cooperative Root: 9 statuses x 3 contexts (T1, T2, none) x 2.
    assert single == {"v": 1490, "c": 18 + 2 * 1488 + 3 * 1488, "total": 8948}
    assert coop["total"] == 8948 - 18 + 54
    assert com["total"] == coop["total"] + 18  # the own (Not-Communicate) Root values
    assert PAPER_COUNTS == {"states_single_agent": 1116, "states_flat_two_robots": 246016}
    assert PAPER_COUNTS["states_single_agent"] == N_VIEWS


def test_flat_q_is_offered_pick_and_put_only_where_they_act() -> None:
    world = TrashWorld(starts=(SINGLE_START,))
    options = flat_options(world)
    t1 = world.location(0, 6, 0) * 9  # at T1 facing N, both cans full
    assert int(Action.PICK) in options[t1] and int(Action.PUT) not in options[t1]
    carrying_t2 = t1 + 1  # T2 carried: no room for T1's trash (capacity 1)
    assert int(Action.PICK) not in options[carrying_t2]
    dump = world.location(12, 10, 2) * 9
    assert int(Action.PUT) in options[dump + 3] and int(Action.PUT) not in options[dump]


def _run(dispatcher: str, seed: int, horizon: int, **settings: object) -> dict[str, object]:
    controller = TESTBED.controllers.build(dispatcher, settings)
    return TESTBED.simulate(load_scenario("trash"), controller, seed=seed, horizon=horizon).summary


def test_a_cooperating_pair_finishes_in_far_fewer_steps_than_one_robot() -> None:
    # The paper's Figure 3 claim, on the same seeds and the same 30,000-step budget.
    for seed in (1, 2):
        single = _run("single-hrl-v0", seed, 30_000)
        coop = _run("coop-hrl-v0", seed, 30_000)
        assert coop["mean_steps_per_episode"] < 0.75 * single["mean_steps_per_episode"]
        assert coop["episodes"] > single["episodes"]


def test_runs_are_deterministic_and_seeds_differ() -> None:
    first = _run("coop-hrl-v0", 7, 5000)
    assert _run("coop-hrl-v0", 7, 5000) == first
    assert _run("coop-hrl-v0", 8, 5000) != first


def test_a_saved_policy_loads_frozen_and_acts_as_trained(tmp_path: Path) -> None:
    scenario = load_scenario("trash")
    trained = TESTBED.controllers.build("coop-hrl-v0")
    TESTBED.simulate(scenario, trained, seed=3, horizon=60_000)
    path = tmp_path / "coop.npz"
    trained.save_policy(path)
    frozen = TESTBED.controllers.build("coop-hrl-v0")
    frozen.load_policy(path)
    frozen.set_evaluation(True)
    summary = TESTBED.simulate(scenario, frozen, seed=1001, horizon=2000).summary
    assert summary["episodes_finished"] == summary["episodes"] >= 30
    assert summary["mean_steps_per_episode"] < 50  # the optimum is 38
    single = TESTBED.controllers.build("single-hrl-v0")
    with pytest.raises(ValueError, match="policy is for learner 'trash-hrl-coop'"):
        single.load_policy(path)
        TESTBED.simulate(scenario, single, seed=1, horizon=10)


def test_flat_q_learns_too_but_slowly() -> None:
    learner = TrashFlatQ()
    summary = TESTBED.simulate(load_scenario("trash"), learner, seed=1, horizon=20_000).summary
    assert summary["robots"] == 1
    assert summary["first_episode_steps"] > 84  # the optimum for one robot
    assert summary["episodes"] >= 5
    assert learner.stats()["values_per_agent"] == 1116 * 14


def test_settings_are_checked_by_name() -> None:
    with pytest.raises(ValueError, match=r"alpha must be in \[0.0, 1.0\] \(got 2.0\)"):
        TrashHRL(alpha=2.0)
    with pytest.raises(ValueError, match="comm_cost and communicate are settings of com-coop"):
        TrashHRL(mode="coop", comm_cost=1.0)
    with pytest.raises(ValueError, match="mode must be one of single, selfish, coop, com-coop"):
        TrashHRL(mode="coop-nav")
    assert isinstance(TrashHRL().settings, Settings)


def test_com_coop_learns_the_task_and_when_to_communicate() -> None:
    controller = TESTBED.controllers.build("com-coop-hrl-v0", {"comm_cost": 1.0})
    summary = TESTBED.simulate(load_scenario("trash"), controller, seed=1, horizon=30_000).summary
    assert summary["first_episode_steps"] == 5000  # cut
    assert summary["mean_steps_per_episode"] < 100
    stats = controller.stats()
    assert 0.0 < stats["communication_share"] < 1.0
    assert stats["values_per_agent"] == 8948 - 18 + 54 + 18


def test_the_two_robots_start_where_figure_1_draws_them() -> None:
    scenario = load_scenario("trash")
    assert scenario.robots.start == PAPER_STARTS
    assert scenario.robots.single_start == SINGLE_START
    assert np.isclose(scenario.metrics.tail_share, 0.1)


def test_all_goals_navigation_updates_can_be_switched_off() -> None:
    world = TrashWorld()
    shared = build_graph(world).graph
    alone = build_graph(world, share_navigation=False).graph
    assert [task.shares_with for task in shared.subtasks[3:6]] == [(4, 5), (3, 5), (3, 4)]
    assert [task.shares_with for task in alone.subtasks[3:6]] == [(), (), ()]


def test_progress_reaches_the_horizon_and_debug_checks_the_world() -> None:
    reached: list[float] = []
    controller = TESTBED.controllers.build("selfish-hrl-v0")
    outcome = TESTBED.simulate(
        load_scenario("trash"),
        controller,
        seed=2,
        horizon=4000,
        debug=True,
        progress=reached.append,
    )
    assert reached == sorted(reached) and reached[-1] == 4000.0
    assert outcome.summary["steps"] == 4000
    # The episode the horizon cut is left out: the rows' last clock is before the horizon.
    assert outcome.rows[-1][0] <= 4000 and len(outcome.rows) == outcome.summary["episodes"]
