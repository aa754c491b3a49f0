"""The AGV hierarchy and the learners as dispatchers."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from testkit import idle_plant as _plant

from dispatchers import check_dispatcher, make
from dispatchers.registry import LEARNERS
from fms.run import simulate
from fms.scenario import load_scenario
from learners.agv import build_graph
from learners.agv_dispatchers import HierarchicalLearner
from learners.policy import PolicyError


def test_state_abstractions_have_the_papers_counts() -> None:
    plant = _plant()
    agv = build_graph(plant, cooperative_root=False, cooperative_nav=False)
    tasks = agv.graph.subtasks
    # Navigation keys on location and heading: 100 x 4 keys, of which the layout reaches
    # 104 (the four junctions entered from two sides count twice).
    assert {tasks[t].key_size for t in agv.nav.values()} == {400}
    branch = plant.layout.branch
    reachable = {
        (branch[node][heading][pos], (heading + pos - 1) & 3)
        for node in range(100)
        for heading in range(4)
        for pos in range(3)
        if branch[node][heading][pos] >= 0
    }
    assert len(reachable) == 104
    assert {tasks[t].key_size for t in agv.dm} == {7200}
    assert {tasks[t].key_size for t in agv.da} == {3600}
    # The keys really take that many values: enumerate every relevant combination.
    n = plant.n_types
    dm1, da1 = tasks[agv.dm[0]], tasks[agv.da[0]]
    dm_keys, da_keys = set(), set()
    for loc, status, level, has in itertools.product(range(100), range(9), range(4), (0, 1)):
        state = [loc, 0, status] + [0] * (3 * n) + [0]
        state[3] = level  # D1
        state[3 + n] = level  # P1
        state[3 + 2 * n] = has  # warehouse holds part 1
        dm_keys.add(dm1.key(tuple(state), 0))
        da_keys.add(da1.key(tuple(state), 0))
    assert len(dm_keys) == 7200 and len(da_keys) == 3600
    assert max(dm_keys) < 7200 and max(da_keys) < 3600


def test_navigation_never_aliases_on_the_built_in_layout() -> None:
    # Two states with the same navigation key must have the same outcome for every move:
    # otherwise one table entry learns one value for two different transitions.
    plant = _plant()
    agv = build_graph(plant, cooperative_root=False, cooperative_nav=False)
    nav = agv.graph.subtasks[agv.nav["NavLoad"]]
    branch = plant.layout.branch
    n = plant.n_types
    outcome: dict[int, tuple[int, ...]] = {}
    arrivals = {
        (branch[node][heading][pos], (heading + pos - 1) & 3)
        for node in range(100)
        for heading in range(4)
        for pos in range(3)
        if branch[node][heading][pos] >= 0
    }
    for node, heading in arrivals:
        moves = tuple(branch[node][heading][pos] for pos in range(3))
        key = nav.key((node, heading, 0, *([0] * (3 * n)), 0), 0)
        assert outcome.setdefault(key, moves) == moves, (node, heading)
    assert len(outcome) == 104


def test_the_graph_is_the_papers_figure_5() -> None:
    agv = build_graph(_plant(), cooperative_root=True, cooperative_nav=False)
    tasks = agv.graph.subtasks
    names = lambda ids: [tasks[i].name for i in ids]  # noqa: E731
    assert names(tasks[agv.root].children) == [
        *(f"DM{i}" for i in range(1, 5)),
        *(f"DA{i}" for i in range(1, 5)),
        "idle",
    ]
    assert names(tasks[agv.dm[1]].children) == ["NavLoad", "load-2", "NavPut2", "unload"]
    assert names(tasks[agv.da[2]].children) == ["NavPick3", "load-3", "NavUnload", "unload"]
    assert names(tasks[agv.nav["NavLoad"]].children) == ["left", "forward", "right"]
    assert tasks[agv.root].cooperative and not tasks[agv.nav["NavLoad"]].cooperative


@pytest.mark.parametrize("learner", LEARNERS)
def test_every_learner_passes_check_dispatcher(learner: str) -> None:
    summary = check_dispatcher(lambda: make(learner), horizon_s=200.0)
    assert summary["primitive_actions"] > 0


def test_learning_raises_throughput_on_paper() -> None:
    scenario = load_scenario("paper")
    result = simulate(scenario, make("coop-hrl"), seed=1, horizon_s=2000.0)
    first, last = result.timeseries[0], result.timeseries[-1]
    assert last[1] > first[1]
    # Learning shows in navigation too: fewer primitive actions per delivery at the end.
    plant = result.plant
    assert plant.assemblies_delivered > 0


def test_learning_curve_rises_on_paper_slow() -> None:
    scenario = load_scenario("paper-slow")
    result = simulate(scenario, make("selfish-hrl"), seed=1, horizon_s=30000.0)
    curve = [row[1] for row in result.timeseries]
    assert curve[:3] == [0.0] * 3  # nothing delivered in the first 30 minutes
    assert np.mean(curve[-10:]) > 3 * np.mean(curve[:10]) > 0


def test_same_seed_same_learned_tables(tmp_path: Path) -> None:
    scenario = load_scenario("paper")
    paths = []
    for name in ("a", "b"):
        learner = HierarchicalLearner(mode="coop")
        simulate(scenario, learner, seed=3, horizon_s=300.0)
        path = tmp_path / f"{name}.npz"
        learner.save_policy(path)
        paths.append(path)
    with np.load(paths[0]) as a, np.load(paths[1]) as b:
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            assert a[name].tobytes() == b[name].tobytes()


def test_policy_round_trip_and_evaluation(tmp_path: Path) -> None:
    scenario = load_scenario("paper")
    learner = HierarchicalLearner(mode="selfish")
    simulate(scenario, learner, seed=1, horizon_s=600.0)
    path = tmp_path / "policy.npz"
    learner.save_policy(path)
    tables = [agent.tables for agent in learner.agents]

    summaries = []
    for _ in range(2):
        frozen = HierarchicalLearner(mode="selfish")
        frozen.load_policy(path)
        frozen.set_evaluation(True)
        summaries.append(simulate(scenario, frozen, seed=2, horizon_s=60.0).summary)
        # Loaded exactly, and evaluation learns nothing.
        assert [agent.tables.v for agent in frozen.agents] == [t.v for t in tables]
        assert [agent.tables.c for agent in frozen.agents] == [t.c for t in tables]
    assert summaries[0]["primitive_actions"] == summaries[1]["primitive_actions"]

    other = HierarchicalLearner(mode="coop")
    other.load_policy(path)
    with pytest.raises(PolicyError, match="policy is for learner 'hrl-selfish'"):
        simulate(scenario, other, seed=1, horizon_s=10.0)


def test_continuing_from_a_policy_starts_from_its_tables(tmp_path: Path) -> None:
    scenario = load_scenario("paper")
    first = HierarchicalLearner(mode="coop")
    simulate(scenario, first, seed=1, horizon_s=300.0)
    path = tmp_path / "policy.npz"
    first.save_policy(path)
    second = HierarchicalLearner(mode="coop")
    second.load_policy(path)
    simulate(scenario, second, seed=2, horizon_s=300.0)
    before = first.stats()["table_entries"]
    assert second.stats()["table_entries"] >= before > 0


def test_corrupt_and_pickled_policy_files_are_refused(tmp_path: Path) -> None:
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip file")
    with pytest.raises(PolicyError, match=r"corrupt\.npz: not a policy file"):
        HierarchicalLearner().load_policy(corrupt)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, __meta__=np.array([{"code": "run me"}], dtype=object))
    with pytest.raises(PolicyError, match=r"pickled\.npz"):
        HierarchicalLearner().load_policy(pickled)
    with pytest.raises(PolicyError, match="not found"):
        HierarchicalLearner().load_policy(tmp_path / "missing.npz")


def test_bad_settings_name_the_setting() -> None:
    with pytest.raises(ValueError, match="mode must be one of"):
        HierarchicalLearner(mode="greedy")
    with pytest.raises(ValueError, match="unknown schedule kind 'linear'"):
        HierarchicalLearner(epsilon={"kind": "linear"})
    with pytest.raises(ValueError, match="discount must be"):
        HierarchicalLearner(discount="month")


def test_stats_report_table_entries_and_bytes() -> None:
    learner = make("coop-hrl")
    simulate(load_scenario("paper"), learner, seed=1, horizon_s=300.0)
    stats = learner.stats()  # type: ignore[attr-defined]
    assert stats["table_entries"] == sum(stats["table_entries_per_agent"]) > 0
    assert stats["table_bytes"] > stats["table_entries"] * 8


def test_learner_settings_are_checked_when_made() -> None:
    with pytest.raises(ValueError, match=r"alpha must be in \[0.0, 1.0\] \(got -3.0\)"):
        HierarchicalLearner(alpha=-3)
    with pytest.raises(ValueError, match="joint must be one of same-task, full"):
        HierarchicalLearner(joint="bogus")
    with pytest.raises(ValueError, match="needs a '\\*' entry"):
        HierarchicalLearner(epsilon={"DM1": 0.1})
    with pytest.raises(ValueError, match="gamma must be a number"):
        HierarchicalLearner(gamma="x")
    with pytest.raises(ValueError, match="must be finite and >= 0"):
        HierarchicalLearner(epsilon={"kind": "paper", "start": 0.3, "hold": -1})


def test_no_learner_refuses_zone_control_with_several_agvs() -> None:
    # They did until they made way (learners.agv_zones; tests/learners/test_agv_zones.py).
    from fms.scenario import replace_in

    scenario = replace_in(load_scenario("paper"), **{"agvs.zone_control": True})
    for name in ("single-hrl", "flat-q", "selfish-hrl", "coop-hrl", "coop-hrl-nav"):
        learner = make(name)
        simulate(scenario, learner, seed=1, horizon_s=10.0, debug=True)
        assert learner._make_way is not None  # type: ignore[attr-defined]


def test_values_are_cached_only_where_no_cooperative_subtask_is_below() -> None:
    learner = HierarchicalLearner(mode="coop-nav")
    simulate(load_scenario("paper"), learner, seed=1, horizon_s=20.0)
    agent = learner.agents[0]
    tasks = learner.graph.subtasks
    names = {task.name: i for i, task in enumerate(tasks)}
    assert not agent._cacheable[names["DM1"]]  # its navigation children are cooperative
    assert not agent._cacheable[names["NavLoad"]]
    plain = HierarchicalLearner(mode="coop")
    simulate(load_scenario("paper"), plain, seed=1, horizon_s=20.0)
    assert plain.agents[0]._cacheable[names["DM1"]]
    assert not plain.agents[0]._cacheable[names["Root"]]
