"""COM-Cooperative HRL in the MAXQ core, on the multi-agent taxi (``testbeds.taxi.learners``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from learners.maxq import Settings
from testbeds.taxi import TESTBED
from testbeds.taxi.graph import U_ROOT, taxi_graph, value_count
from testbeds.taxi.learners import TaxiHRL
from testbeds.taxi.sim import TaxiSim

SCENARIO = TESTBED.load_scenario("taxi-rate10")


class _Recording:
    """Wraps a controller and records every action it answers, in order."""

    def __init__(self, inner: TaxiHRL) -> None:
        self.inner = inner
        self.actions: list[int] = []

    def bind(self, sim: TaxiSim, rng: object) -> None:
        self.inner.bind(sim, rng)  # type: ignore[arg-type]

    def act(self, taxi: int, reward: float, now: int) -> int:
        action = self.inner.act(taxi, reward, now)
        self.actions.append(action)
        return action


def _run(controller: TaxiHRL, steps: int, seed: int = 7) -> tuple[_Recording, dict[str, object]]:
    recording = _Recording(controller)
    outcome = TESTBED.simulate(SCENARIO, recording, seed=seed, horizon=steps)
    return recording, outcome.summary


def test_always_communicating_at_cost_0_makes_cooperative_hrls_decisions() -> None:
    coop, coop_summary = _run(TaxiHRL(mode="coop"), 20_000)
    com, com_summary = _run(TaxiHRL(mode="com-coop", communicate="always", comm_cost=0), 20_000)
    assert com.actions == coop.actions
    assert com_summary["passengers_delivered"] == coop_summary["passengers_delivered"]
    # The same joint tables, entry for entry; the Not-Communicate tables stay empty.
    for a, b in zip(coop.inner.agents, com.inner.agents, strict=True):
        assert a.tables.c == b.tables.c
        assert all(not table for table in b.tables.n)
    stats = com.inner.stats()
    assert stats["communication_share"] == 1.0
    assert stats["messages"] == 2 * stats["communications"]  # one Ask and one Tell each


def test_a_cheap_communication_is_learned_and_a_prohibitive_one_is_not() -> None:
    # Cost 1000 outweighs any return of the taxi (+20 a delivery): after learning, the
    # taxis stop asking but for exploration (epsilon 0.1 of the decisions, half of those).
    dear = TaxiHRL(mode="com-coop", comm_cost=1000.0, epsilon=0.1)
    _run(dear, 30_000)
    first = dear.stats()
    assert first["communication_share"] < 0.08
    dear.set_evaluation(True)
    before = sum(agent.communications for agent in dear.agents)
    decisions = sum(agent.com_decisions for agent in dear.agents)
    # Frozen and (almost) greedy: it keeps not communicating.
    sim = TaxiSim(SCENARIO, _Continue(dear), seed=99)
    sim.run(5_000)
    asked = sum(agent.communications for agent in dear.agents) - before
    decided = sum(agent.com_decisions for agent in dear.agents) - decisions
    assert decided > 100 and asked / decided < 0.02


class _Continue:
    """Runs a bound controller on a new simulator without rebuilding its agents."""

    def __init__(self, inner: TaxiHRL) -> None:
        self.inner = inner

    def bind(self, sim: TaxiSim, rng: object) -> None:
        self.inner.sim = sim

    def act(self, taxi: int, reward: float, now: int) -> int:
        return self.inner.act(taxi, reward, now)


def test_a_not_communicating_agent_keeps_what_it_was_last_told() -> None:
    learner = TaxiHRL(mode="com-coop", communicate="never")
    _run(learner, 2_000)
    root = learner.graph.root
    # Never asked: it knows nothing of its teammate, whatever the teammate does.
    assert [agent.belief(root) for agent in learner.agents] == [(-1,), (-1,)]
    assert learner.stats()["communications"] == 0


def test_the_belief_changes_only_when_the_agent_asks() -> None:
    learner = TaxiHRL(mode="com-coop", communicate="learned", comm_cost=0.0)
    sim = TaxiSim(SCENARIO, _Recording(learner), seed=3)
    root = learner.graph.root
    a = learner.agents[0]
    told = silent_changes = 0
    for t in range(1, 3_000):
        asked, belief, subscribed = a.communications, a.belief(root), a._communicated[root]
        sim.run(t)
        if a.communications > asked:
            told += 1
            assert a.belief(root)[0] in range(len(U_ROOT))  # a teammate's current subtask
        elif a.belief(root) != belief:
            # Without a new Ask only the end of a subtask chosen after asking moves it:
            # the teammate kept that agent told while it ran.
            assert subscribed
            silent_changes += 1
    assert told > 50
    assert a.com_decisions > told  # it also decided not to ask, and then its belief held


def test_comm_cost_sign_and_range_are_checked() -> None:
    with pytest.raises(ValueError, match=r"comm_cost must be a finite number >= 0 \(got -1.0\)"):
        Settings(
            communicate="learned",
            comm_cost=-1.0,
            first_update="blend",
            evaluation_epsilon=0.01,
            planning=False,
        )
    with pytest.raises(ValueError, match="comm_cost and communicate are settings of com-coop-hrl"):
        TaxiHRL(mode="coop", comm_cost=5)
    with pytest.raises(ValueError, match="communicate must be one of free, learned"):
        Settings(
            communicate="sometimes", first_update="blend", evaluation_epsilon=0.01, planning=False
        )


def test_table_sizes_per_agent() -> None:
    selfish = taxi_graph(cooperative=False)
    coop = taxi_graph(cooperative=True)
    assert value_count(selfish, 2, communication=False) == 5_370
    assert value_count(coop, 2, communication=False) == 34_170
    assert value_count(coop, 2, communication=True) == 38_970


def test_a_com_policy_keeps_both_tables(tmp_path: Path) -> None:
    trained = TaxiHRL(mode="com-coop", comm_cost=1.0)
    _run(trained, 4_000)
    path = tmp_path / "com.npz"
    trained.save_policy(path)
    loaded = TaxiHRL(mode="com-coop", comm_cost=1.0)
    loaded.load_policy(path)
    loaded.set_evaluation(True)
    _run(loaded, 10)
    for a, b in zip(trained.agents, loaded.agents, strict=True):
        assert a.tables.c == b.tables.c and a.tables.n == b.tables.n
        assert any(a.tables.n) and any(a.tables.c)


def test_four_taxis_learn_with_joint_tables_over_three_teammates() -> None:
    scenario = dataclasses.replace(SCENARIO, name="four", taxis=4)
    learner = TaxiHRL(mode="coop")
    summary = TESTBED.simulate(scenario, learner, seed=1, horizon=3_000).summary
    assert summary["passengers_delivered"] > 0
    assert learner.stats()["values_per_agent"] == value_count(learner.graph, 4, communication=False)
    assert value_count(learner.graph, 4, communication=False) == 5_370 + 800 * 6 * (7**3 - 1)


def test_the_same_core_runs_com_on_the_plant_and_matches_coop_when_always_asking() -> None:
    from fms.run import simulate
    from fms.scenario import load_scenario
    from learners.agv_dispatchers import HierarchicalLearner

    plant = load_scenario("paper-slow")
    coop = simulate(plant, HierarchicalLearner(mode="coop"), seed=2, horizon_s=1500.0)
    always = HierarchicalLearner(mode="com-coop", communicate="always")
    com = simulate(plant, always, seed=2, horizon_s=1500.0)
    assert com.summary == coop.summary
    assert always.stats()["communication_share"] == 1.0
    learned = HierarchicalLearner(mode="com-coop", comm_cost=5.0)
    simulate(plant, learned, seed=2, horizon_s=1500.0)
    assert 0.0 < learned.stats()["communication_share"] < 1.0
