"""The MAXQ core on hand-built graphs: updates against values computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from learners.maxq import HierarchicalAgent, Settings, Subtask, Tables, TaskGraph, Team
from learners.schedules import Constant

ALPHA, GAMMA = 0.5, 0.9

# A toy domain: the state is an int; masks force every choice so that the path is known.
#   Root -> A, p2;  A -> p0, p1;  A terminates in state 2.
#   state 0: Root may only start A, A may only run p0; state 1: A may only run p1;
#   state 2: Root may only run p2.


def _graph(*, cooperative: bool = False) -> TaskGraph:
    def root_available(s: int, pos: int) -> bool:
        return (pos == 0) if s < 2 else (pos == 1)

    def a_available(s: int, pos: int) -> bool:
        return pos == s

    return TaskGraph(
        [
            Subtask(
                name="Root",
                children=(1, 4),
                key=lambda s, pos: s,
                key_size=3,
                available=root_available,
                cooperative=cooperative,
            ),
            Subtask(
                name="A",
                children=(2, 3),
                key=lambda s, pos: s,
                key_size=3,
                terminated=lambda s: s == 2,
                available=a_available,
            ),
            Subtask(name="p0", action=0, key=lambda s, pos: s, key_size=3),
            Subtask(name="p1", action=1, key=lambda s, pos: s, key_size=3),
            Subtask(name="p2", action=2, key=lambda s, pos: s, key_size=3),
        ]
    )


def _settings() -> Settings:
    return Settings(
        alpha=Constant(ALPHA),
        epsilon=Constant(0.0),
        gamma=GAMMA,
        first_update="blend",
        evaluation_epsilon=0.01,
        planning=False,
    )


def test_equation_9_updates_every_state_of_the_child_discounted_by_its_age() -> None:
    graph = _graph()
    tables = Tables(graph)
    tables.c[1][1 * 2 + 1] = 2.0  # C(A, s=1, p1)
    tables.v[3][1] = 3.0  # V(p1, s=1)
    tables.v[4][2] = 10.0  # V(p2, s=2)
    agent = HierarchicalAgent(graph, tables, _settings(), np.random.default_rng(0))

    assert agent.step(0, 0.0, 0.0) == 0  # Root -> A -> p0
    assert agent.step(1, -1.0, 1.0) == 1  # A -> p1
    # V(p0, 0) <- 0 + alpha (r - 0);  C(A, 0, p0) <- alpha * gamma * (C(A,1,p1) + V(p1,1))
    assert tables.v[2][0] == pytest.approx(-0.5)
    assert tables.c[1][0 * 2 + 0] == pytest.approx(ALPHA * GAMMA * (2.0 + 3.0))

    assert agent.step(2, -2.0, 2.0) == 2  # A terminated in 2: Root -> p2
    assert tables.v[3][1] == pytest.approx(3.0 + ALPHA * (-2.0 - 3.0))
    # A ended: its completion after p1 is 0 (no pseudo-reward).
    assert tables.c[1][1 * 2 + 1] == pytest.approx(2.0 + ALPHA * (0.0 - 2.0))
    # Root: every state visited during A, the k-th most recent with gamma^k, toward
    # C(Root, 2, p2) + V(p2, 2) = 10.
    assert tables.c[0][1 * 2 + 0] == pytest.approx(ALPHA * GAMMA * 10.0)
    assert tables.c[0][0 * 2 + 0] == pytest.approx(ALPHA * GAMMA**2 * 10.0)
    assert [frame[0] for frame in agent.stack] == [0]


def test_equation_11_keys_joint_values_by_the_others_actions_at_s_and_s_prime() -> None:
    graph = _graph(cooperative=True)
    team = Team(graph, 2)
    tables = Tables(graph)
    me = HierarchicalAgent(graph, tables, _settings(), np.random.default_rng(0), team=team)
    other = HierarchicalAgent(
        graph, Tables(graph), _settings(), np.random.default_rng(1), team=team, index=1
    )
    members = graph.joint_values[0]  # U_root: A and p2, by id
    size = team.context_size(0)
    assert size == len(members) + 1  # one other agent: its U index, or none

    def key(state: int, context: int, pos: int) -> int:
        return (state * size + context) * 2 + pos

    none, doing_a = 0, members[1] + 1
    tables.v[4][2] = 10.0  # V(p2, 2)
    tables.c[0][key(2, none, 1)] = 6.0  # C(Root, 2, other does nothing, p2)

    other.stack.append([1, -1, 0])  # the other agent runs A while I am in states 0 and 1
    team.epoch[1] += 1
    me.step(0, 0.0, 0.0)
    me.step(1, -1.0, 1.0)
    other.stack.pop()  # ... and nothing of U_root by the time I reach state 2
    team.epoch[1] += 1
    me.step(2, -2.0, 2.0)

    target = 6.0 + 10.0  # C(Root, 2, none, p2) + V(p2, 2), with the others at s'
    assert tables.c[0][key(1, doing_a, 0)] == pytest.approx(ALPHA * GAMMA * target)
    assert tables.c[0][key(0, doing_a, 0)] == pytest.approx(ALPHA * GAMMA**2 * target)
    assert key(1, none, 0) not in tables.c[0]  # nothing stored under the wrong context


def test_a_terminating_parent_aborts_its_running_child() -> None:
    # Root -> A, r;  A -> B, q;  B -> p (B never terminates by itself);  A terminates at 5.
    graph = TaskGraph(
        [
            Subtask(name="Root", children=(1, 5), key=lambda s, pos: 0),
            Subtask(
                name="A",
                children=(2, 4),
                key=lambda s, pos: min(s, 9),
                key_size=10,
                terminated=lambda s: s == 5,
                available=lambda s, pos: pos == 0,
            ),
            Subtask(name="B", children=(3,), key=lambda s, pos: min(s, 9), key_size=10),
            Subtask(name="p", action=7, key=lambda s, pos: 0),
            Subtask(name="q", action=8, key=lambda s, pos: 0),
            Subtask(name="r", action=9, key=lambda s, pos: 0),
        ]
    )
    tables = Tables(graph)
    tables.c[0][0 * 2 + 0] = 1.0  # Root prefers A while it can run
    agent = HierarchicalAgent(graph, tables, _settings(), np.random.default_rng(0))
    for state in range(5):
        assert agent.step(state, -1.0, float(state)) == 7
        assert [frame[0] for frame in agent.stack] == [0, 1, 2]  # Root, A, B
    # A terminates in state 5 while B runs: B is aborted with it, control returns to Root.
    assert agent.step(5, -1.0, 5.0) == 9
    assert [frame[0] for frame in agent.stack] == [0]
    # B's completion values inside A learned that A ended (target 0) for the states
    # visited during B; Root's C(Root, s, A) learned A's completion, all states of A.
    assert {key for key in tables.c[1]} == {s * 2 + 0 for s in range(5)}
    assert all(value == 0.0 for value in tables.c[1].values())
    # All five visited states share Root's one key: five updates toward V(Root, 5) = 0
    # (r is unvisited), so the entry decays by (1 - alpha) five times.
    assert tables.c[0][0] == pytest.approx((1.0 - ALPHA) ** 5)


def test_same_seed_gives_the_same_tables_byte_for_byte() -> None:
    def run(seed: int) -> bytes:
        graph = _graph()
        tables = Tables(graph)
        settings = Settings(
            alpha=Constant(0.3),
            epsilon=Constant(0.5),
            gamma=0.95,
            first_update="blend",
            evaluation_epsilon=0.01,
            planning=False,
        )
        agent = HierarchicalAgent(graph, tables, settings, np.random.default_rng(seed))
        rng = np.random.default_rng(99)
        state = 0
        for t in range(300):
            agent.step(state, float(rng.normal()), float(t))
            state = (state + 1) % 3
        arrays = tables.to_arrays("")
        return b"".join(arrays[name].tobytes() for name in sorted(arrays))

    assert run(1) == run(1)


def test_finish_ends_every_subtask_at_a_terminal_state() -> None:
    graph = _graph()
    tables = Tables(graph)
    tables.c[1][1 * 2 + 1] = 4.0
    agent = HierarchicalAgent(graph, tables, _settings(), np.random.default_rng(0))
    agent.step(0, 0.0, 0.0)
    agent.step(1, -1.0, 1.0)
    agent.finish(1, 5.0, 2.0, terminal=True)
    assert tables.v[3][1] == pytest.approx(ALPHA * 5.0)
    assert tables.c[1][1 * 2 + 1] == pytest.approx(4.0 + ALPHA * (0.0 - 4.0))
    assert [frame[0] for frame in agent.stack] == [0] and agent.pending == -1


def test_a_graph_with_a_subtask_at_two_depths_is_rejected() -> None:
    with pytest.raises(ValueError, match="two depths"):
        TaskGraph(
            [
                Subtask(name="Root", children=(1, 2)),
                Subtask(name="A", children=(2,)),
                Subtask(name="p", action=0),
            ]
        )
