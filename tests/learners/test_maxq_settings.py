"""The MAXQ core's settings beyond the paper: aborts, shared navigation, first updates,
and how a frozen agent reads what it never tried."""

from __future__ import annotations

import numpy as np
import pytest

from learners.maxq import HierarchicalAgent, Settings, Subtask, Tables, TaskGraph
from learners.schedules import Constant

ALPHA, GAMMA = 0.5, 0.9

# States are ints. Root -> B, or wait in state 9; B -> Go, GoOther (B ends in state 9: an
# abort from above); Go and GoOther -> p0, p1 and differ only in their goal (3 and 1); p0
# is the only move offered below state 5, p1 above.


def _graph(*, share: bool) -> TaskGraph:
    def moves(s: int) -> tuple[int, ...]:
        return (0,) if s < 5 else (1,)

    def go(name: str, goal: int, other: int) -> Subtask:
        return Subtask(
            name=name,
            children=(4, 5),
            key=_key,
            key_size=10,
            terminated=lambda s: s == goal,
            options=moves,
            shares_with=(other,) if share else (),
        )

    return TaskGraph(
        [
            Subtask(
                name="Root",
                children=(1, 6),
                key=_key,
                key_size=10,
                available=lambda s, pos: pos == (1 if s == 9 else 0),
            ),
            Subtask(
                name="B",
                children=(2, 3),
                key=_key,
                key_size=10,
                terminated=lambda s: s == 9,
                available=lambda s, pos: pos == 0,
            ),
            go("Go", 3, 3),
            go("GoOther", 1, 2),
            Subtask(name="p0", action=0),
            Subtask(name="p1", action=1),
            Subtask(name="wait", action=2),
        ]
    )


def _key(s: int, pos: int) -> int:
    return s


def _agent(graph: TaskGraph, **settings: object) -> HierarchicalAgent:
    full = Settings(
        alpha=Constant(ALPHA),
        epsilon=Constant(0.0),
        gamma=GAMMA,
        first_update="blend",
        evaluation_epsilon=0.01,
        planning=False,
    )
    for name, value in settings.items():
        setattr(full, name, value)
    return HierarchicalAgent(graph, Tables(graph), full, np.random.default_rng(0))


def test_an_aborted_subtask_learns_nothing_from_its_abort() -> None:
    for abort_without_update, learned in ((True, False), (False, True)):
        agent = _agent(_graph(share=False), abort_without_update=abort_without_update)
        agent.step(0, 0.0, 0.0)  # Root -> B -> Go -> p0
        agent.step(9, -1.0, 1.0)  # B ends in 9: Go, short of its goal 3, is cut short
        go = agent.tables.c[2]
        assert (0 * 2 + 0 in go) is learned
        # B itself terminated: its completion of Go in state 0 gets B's pseudo-reward 0.
        assert agent.tables.c[1] == {0 * 2 + 0: 0.0}


def test_a_move_under_one_navigation_also_teaches_the_ones_it_shares_with() -> None:
    agent = _agent(_graph(share=True), first_update="target")
    agent.tables.c[2][2 * 2 + 0] = -4.0  # C(Go, s=2, p0)
    agent.tables.v[4][0] = -1.0  # V(p0)
    agent.step(0, 0.0, 0.0)
    agent.step(1, -1.0, 1.0)  # 1 is GoOther's goal: its target is its pseudo-reward 0
    agent.step(2, -1.0, 2.0)
    go, other = agent.tables.c[2], agent.tables.c[3]
    assert other[0 * 2 + 0] == 0.0  # reached GoOther's goal from 0: nothing more to pay
    # From 1, GoOther's value of p0 is gamma * (V(p0) + C(GoOther, 2, p0) = 0, unseen).
    assert other[1 * 2 + 0] == pytest.approx(GAMMA * (-1.0 + 0.0))
    # Go's own update in state 1: gamma * (V(p0) + C(Go, 2, p0)).
    assert go[1 * 2 + 0] == pytest.approx(GAMMA * (-1.0 - 4.0))


def test_sharing_needs_the_same_children_and_key() -> None:
    graph = _graph(share=True)
    tasks = list(graph.subtasks)
    tasks[3] = Subtask(name="GoOther", children=(4,), key=_key, shares_with=(2,))
    with pytest.raises(ValueError, match="shares its transitions with"):
        TaskGraph(tasks)


def test_the_first_update_writes_the_target_or_blends_it() -> None:
    for first_update, expected in (("target", -1.0), ("blend", ALPHA * -1.0)):
        agent = _agent(_graph(share=False), first_update=first_update)
        agent.step(0, 0.0, 0.0)
        agent.step(1, -1.0, 1.0)
        assert agent.tables.v[4][0] == pytest.approx(expected)
    # With alpha 0 nothing is learned, whatever the first-update rule.
    agent = _agent(_graph(share=False), first_update="target", alpha=Constant(0.0))
    agent.step(0, 0.0, 0.0)
    agent.step(1, -1.0, 1.0)
    assert agent.tables.v[4][0] == 0.0


def test_a_frozen_agent_reads_unseen_completions_as_its_setting_says() -> None:
    graph = _graph(share=False)
    for rule, expected in (("mean", (-3.0, -20.0)), ("worst", (-20.0, -20.0)), ("zero", (0, 0))):
        agent = _agent(graph, frozen_unseen=rule)
        table = agent.tables.c[2]
        table.update({0 * 2 + 0: -2.0, 1 * 2 + 0: -4.0, 6 * 2 + 1: -20.0})
        assert agent._unseen_completion(2) == [0.0, 0.0]  # learning: optimism
        agent.settings.learning = False
        assert tuple(agent._unseen_completion(2)) == expected
    with pytest.raises(ValueError, match="frozen_unseen must be one of mean, worst, zero"):
        Settings(
            frozen_unseen="best", first_update="blend", evaluation_epsilon=0.01, planning=False
        )
