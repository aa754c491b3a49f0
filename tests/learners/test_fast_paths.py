"""The MAXQ core's fast agent learns and chooses exactly as its reference agent.

``HierarchicalAgent`` (``learners.maxq.fast``) writes out the steps agents spend most of
their time in (a primitive child of the root that ends, a leaf and navigation that go on,
all-goals sharing) and keeps values it has computed until the tables change;
``ReferenceAgent`` (``learners.maxq.agent``) takes the general path alone. The same seeded
run with either must make the same choices and end with the same tables, entry for entry
and bit for bit. The learners build their agents from the class a run names here
(``_built_with``).

Both runs draw from one pre-drawn stream of uniforms that never runs out: the fast leaf steps
(``fast_steps.leaf_step``, ``plain_leaf_step``) refill the stream when fewer than two draws
are left, the general path only when it is empty, so past a refill the two would draw
different numbers (the leaf steps' rule is older than these tests and pinned by the seeded
results elsewhere).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from fms.run import simulate
from fms.scenario import load_scenario
from learners.agv_dispatchers import HierarchicalLearner
from learners.maxq import (
    HierarchicalAgent,
    ReferenceAgent,
    Settings,
    Subtask,
    Tables,
    TaskGraph,
    Team,
)
from learners.maxq.planning import Planning
from learners.schedules import Constant
from learners.team import TeamLearner
from testbeds import load_scenario as load_testbed_scenario
from testbeds.taxi import TESTBED as TAXI
from testbeds.taxi.graph import encode, taxi_graph
from testbeds.taxi.learners import TaxiHRL
from testbeds.taxi.sim import TaxiSim
from testbeds.trash import TESTBED as TRASH

DRAWS = 60_000
"""Uniforms pre-drawn per agent: more than any run below uses."""


@contextlib.contextmanager
def _built_with(general: bool) -> Iterator[type[ReferenceAgent]]:
    """Within the block the learners build ``ReferenceAgent``s (``general``) or, as they
    do, ``HierarchicalAgent``s; yields the class."""
    agent_class = ReferenceAgent if general else HierarchicalAgent
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(TeamLearner, "agent_class", agent_class)
        yield agent_class


def _prepare(agents: list[ReferenceAgent], general: bool) -> None:
    for agent in agents:
        assert type(agent) is (ReferenceAgent if general else HierarchicalAgent)
        agent._uniforms[:0] = agent.rng.random(DRAWS).tolist()


def _prepare_on_bind(learner: HierarchicalLearner, general: bool) -> None:
    """Have ``learner`` ``_prepare`` its agents as soon as it binds its plant (it builds
    them there). The learner's class is a Python class, so its ``bind`` may be wrapped."""
    bind = learner.bind

    def bind_and_prepare(plant, rng):  # type: ignore[no-untyped-def]
        bind(plant, rng)
        _prepare(learner.agents, general)

    learner.bind = bind_and_prepare  # type: ignore[method-assign]


def _tables(agents: list[ReferenceAgent]) -> list[dict[int, Any]]:
    """Every V, C and Not-Communicate table, and the planning model where one is kept."""
    tables: list[dict[int, Any]] = []
    for agent in agents:
        tables.extend((*agent.tables.v, *agent.tables.c, *agent.tables.n))
        tables.extend(agent.tables.model or [])
    return tables


class _Recording:
    """A taxi controller that records every action of ``inner``; fast or reference agents."""

    def __init__(self, inner: TaxiHRL, *, general: bool) -> None:
        self.inner = inner
        self.general = general
        self.actions: list[int] = []

    def bind(self, sim: TaxiSim, rng: np.random.Generator) -> None:
        self.inner.bind(sim, rng)
        _prepare(self.inner.agents, self.general)

    def act(self, taxi: int, reward: float, now: int) -> int:
        action = self.inner.act(taxi, reward, now)
        self.actions.append(action)
        return action


def _taxi_run(
    settings: dict[str, Any],
    *,
    taxis: int,
    general: bool,
    steps: int = 6000,
    mutate: Callable[[HierarchicalAgent], None] | None = None,
) -> tuple[list[int], list[dict[int, Any]], int]:
    recording = _Recording(TaxiHRL(**settings), general=general)
    scenario = dataclasses.replace(TAXI.load_scenario("taxi-rate10"), taxis=taxis)
    with _built_with(general):
        sim = TaxiSim(scenario, recording, seed=5)
    if mutate is not None:
        for agent in recording.inner.agents:
            mutate(agent)
    sim.run(steps)
    agents = recording.inner.agents
    assert all(len(agent._uniforms) > 0 for agent in agents)  # the stream never ran out
    return recording.actions, _tables(agents), sum(agent.communications for agent in agents)


TAXI_SETTINGS = [
    pytest.param({"mode": "coop"}, 2, id="coop"),
    pytest.param({"mode": "coop", "epsilon": 0.5, "alpha": 0.3}, 3, id="coop-random-3-taxis"),
    pytest.param({"mode": "coop", "root_state": "paper", "first_update": "blend"}, 2, id="paper"),
    pytest.param({"mode": "com-coop", "comm_cost": 1.0}, 2, id="com-learned"),
    pytest.param({"mode": "com-coop", "communicate": "always"}, 3, id="com-always"),
    pytest.param({"mode": "com-coop", "communicate": "never"}, 2, id="com-never"),
    pytest.param({"mode": "selfish"}, 2, id="selfish"),
]


@pytest.mark.parametrize(("settings", "taxis"), TAXI_SETTINGS)
def test_taxi_fast_paths_choose_and_update_as_the_general_path(
    settings: dict[str, Any], taxis: int
) -> None:
    fast = _taxi_run(settings, taxis=taxis, general=False)
    general = _taxi_run(settings, taxis=taxis, general=True)
    assert fast[0] == general[0]  # every action of every taxi
    assert fast[1] == general[1]  # every V, C and Not-Communicate table, entry for entry
    assert fast[2] == general[2]  # the same communications
    assert 4 in fast[0] and len(set(fast[0])) > 5  # the run waits at Root and does the rest


def test_a_wrong_fast_path_is_caught() -> None:
    # A mutant: navigation's fast step forgets the all-goals updates of the other Nav X.
    def forget_sharing(agent: HierarchicalAgent) -> None:
        for plain in agent._plain_leaf:
            if plain is not None:
                plain.shared = []

    general = _taxi_run({"mode": "coop"}, taxis=2, general=True)
    mutant = _taxi_run({"mode": "coop"}, taxis=2, general=False, mutate=forget_sharing)
    assert mutant[1] != general[1]


def test_agv_fast_paths_choose_and_update_as_the_general_path() -> None:
    # The plant's coop-hrl: idle is a primitive child of the cooperative Root.
    tables = []
    for general in (False, True):
        learner = HierarchicalLearner(mode="coop")
        _prepare_on_bind(learner, general)
        with _built_with(general):
            simulate(load_scenario("paper-slow"), learner, seed=2, horizon_s=3000.0)
        tables.append(_tables(learner.agents))
        assert learner.agents[0].tables.model  # the learner records its planning model
    assert tables[0] == tables[1]
    assert sum(len(table) for table in tables[0]) > 1000


@pytest.mark.parametrize(
    ("mode", "settings"),
    [
        ("coop", {}),
        ("selfish", {}),
        # Navigation's tables as dicts: the plain leaf's dict sweep.
        ("selfish", {"share_navigation": False}),
        # Navigation not a plain leaf over dense tables: the reference's sweeps.
        ("selfish", {"legal_only": False}),
    ],
)
def test_agv_planning_sweeps_as_the_general_path(mode: str, settings: dict[str, Any]) -> None:
    # ``fast_planning.consolidate`` against ``Planning.consolidate``: two learners that
    # learned the same (seeded) run plan their tables, one each way, loosely then to the
    # fixed point, and must end with the same tables, bit for bit, after as many sweeps.
    results = []
    for general in (False, True):
        learner = HierarchicalLearner(mode=mode, planning="end", **settings)
        simulate(load_scenario("paper-slow"), learner, seed=2, horizon_s=6000.0)
        sweeps = []
        for tolerance in (1e-3, 1e-6):
            for agent in learner.agents:
                assert isinstance(agent, HierarchicalAgent)
                if general:
                    sweeps.append(Planning.consolidate(agent, tolerance=tolerance))
                else:
                    sweeps.append(agent.consolidate(tolerance=tolerance))
        tables = [
            {key: value.hex() for key, value in table.items()}
            for agent in learner.agents
            for table in (*agent.tables.v, *agent.tables.c)
        ]
        results.append((sweeps, tables, [agent.tables.version for agent in learner.agents]))
    assert results[0] == results[1]
    assert max(results[0][0]) > 5  # planning moved the tables for several sweeps


def test_agv_periodic_planning_as_the_general_path() -> None:
    # Planning every 2,000 s while learning, then at the end: what the fast planning keeps
    # from one call to the next (``fast_planning.Kept``) must follow every new record. The
    # general run is the reference agent's throughout (its steps and ``Planning.consolidate``):
    # a compiled agent (mypyc, setup.py) calls its own methods directly, so patching one
    # method of its class would leave the run on the fast planning.
    results = []
    for general in (False, True):
        learner = HierarchicalLearner(mode="coop", planning_every_s=2000.0)
        _prepare_on_bind(learner, general)
        with _built_with(general):
            run = simulate(load_scenario("paper-slow"), learner, seed=3, horizon_s=8000.0)
            learner.end_training()
        tables = [
            {key: value.hex() for key, value in table.items()}
            for agent in learner.agents
            for table in (*agent.tables.v, *agent.tables.c)
        ]
        sweeps = (learner._periodic_sweeps, learner._planning_sweeps)
        results.append((run.summary, sweeps, tables))
    assert results[0] == results[1]
    assert results[0][1][0] > 3 * len(learner.agents)  # every periodic call swept


@pytest.mark.parametrize("name", ["coop-hrl-v0", "com-coop-hrl-v0"])
def test_trash_fast_paths_choose_and_update_as_the_general_path(name: str) -> None:
    summaries = []
    tables = []
    for general in (False, True):
        kwargs = {"comm_cost": 1.0} if name.startswith("com") else {}
        controller = TRASH.controllers.build(name, kwargs)
        bind = controller.bind

        def bind_and_prepare(world, rng, bind=bind, controller=controller, general=general):  # type: ignore[no-untyped-def]
            bind(world, rng)
            _prepare(controller.agents, general)

        controller.bind = bind_and_prepare
        with _built_with(general):
            outcome = TRASH.simulate(
                load_testbed_scenario("trash"), controller, seed=3, horizon=6000
            )
        summaries.append(outcome.summary)
        tables.append(_tables(controller.agents))
    assert summaries[0] == summaries[1]
    assert tables[0] == tables[1]


def test_kept_values_follow_every_change_of_the_tables_and_the_teammates() -> None:
    # Random traces of reads and writes: an agent with kept values and one on the general
    # path share their tables and their teammate, and must read the same Q values and V
    # everywhere, after any update (which moves the tables' version, as the updates do)
    # and any change of what the teammate runs (which moves the team's epoch).
    graph = taxi_graph(cooperative=True)
    team = Team(graph, 2)
    tables = Tables(graph)
    fast = HierarchicalAgent(
        graph,
        tables,
        Settings(first_update="blend", evaluation_epsilon=0.01, planning=False),
        np.random.default_rng(0),
        team=team,
    )
    general = ReferenceAgent(
        graph,
        tables,
        Settings(first_update="blend", evaluation_epsilon=0.01, planning=False),
        np.random.default_rng(0),
        team=team,
    )
    teammate = HierarchicalAgent(
        graph,
        Tables(graph),
        Settings(first_update="blend", evaluation_epsilon=0.01, planning=False),
        np.random.default_rng(1),
        team=team,
        index=1,
    )
    rng = np.random.default_rng(7)
    root = graph.root
    composite = [i for i, task in enumerate(graph.subtasks) if not task.primitive]
    states = [
        encode(int(rng.integers(25)), int(rng.integers(5)), rng.integers(0, 5, 4).tolist())
        for _ in range(12)
    ]
    compared = 0
    state = states[0]
    for _ in range(1500):
        if rng.random() < 0.3:
            state = states[int(rng.integers(len(states)))]  # else the same state again
        event = rng.random()
        if event < 0.3:
            # An entry this state reads, under a random joint context at the root.
            task_id = int(rng.choice(composite))
            task = graph.subtasks[task_id]
            key = task.key(state, 0)
            if task.cooperative:
                size = team.context_size(task_id)
                key = key * size + int(rng.integers(size))
            key = key * len(task.children) + int(rng.integers(len(task.children)))
            tables.c[task_id][key] = float(rng.normal())
            if task_id != root:
                tables.version += 1
        elif event < 0.4:
            primitive = int(rng.integers(1, 11))  # north .. pickB
            tables.v[primitive][int(rng.integers(8))] = float(rng.normal())
            tables.version += 1
        elif event < 0.5:
            teammate.stack[0][1] = int(rng.integers(-1, 6))  # what it runs at Root
            team.epoch[1] += 1
        assert fast._qs(root, state) == general._qs(root, state)
        for task_id in composite:
            assert fast.value(task_id, state) == general.value(task_id, state)
            if task_id != root and not graph.subtasks[task_id].terminated(state):
                assert fast._qs(task_id, state) == general._qs(task_id, state)
        compared += 1
    assert compared == 1500 and len(tables.c[root]) > 20


def test_a_teammate_that_ends_its_episode_at_root_is_seen_to_run_nothing() -> None:
    # A taxi with no passenger anywhere can only Wait (a primitive child of Root); when its
    # episode ends there, its teammate, who keeps its view of the team across its own
    # choices, must see that it runs nothing any more.
    graph = taxi_graph(cooperative=True)
    team = Team(graph, 2)
    me = HierarchicalAgent(
        graph,
        Tables(graph),
        Settings(first_update="blend", evaluation_epsilon=0.01, planning=False),
        np.random.default_rng(0),
        team=team,
    )
    other = HierarchicalAgent(
        graph,
        Tables(graph),
        Settings(first_update="blend", evaluation_epsilon=0.01, planning=False),
        np.random.default_rng(1),
        team=team,
        index=1,
    )
    idle = encode(12, 0, [0, 0, 0, 0])
    wait = graph.joint_values[graph.root][graph.index("Wait")]
    other.step(idle, 0.0, 0.0)
    me.step(idle, 0.0, 0.0)
    assert me._context(graph.root) == (wait,)
    other.finish(idle, -1.0, 1.0, False)
    me.step(idle, -1.0, 1.0)  # my own choice at Root: my view of the team is kept
    assert me._context(graph.root) == team.others(0, graph.root) == (-1,)


def _two_idles_graph() -> TaskGraph:
    """A cooperative Root with two primitive children (two kinds of idling) and a plain
    leaf that may start where it has already terminated (its initiation predicate is not
    the negation of its termination), so the fast paths meet what the taxi never shows."""
    idle_a = Subtask(name="idleA", action=0)
    idle_b = Subtask(name="idleB", action=1)
    left = Subtask(name="left", action=2)
    right = Subtask(name="right", action=3)
    both = (0, 1)

    def moves(s: int) -> tuple[int, ...]:
        return both

    leaf = Subtask(
        name="Walk",
        children=(3, 4),
        key=lambda s, pos: s,
        key_size=12,
        terminated=lambda s: s % 3 == 0,
        initiable=lambda s: s % 2 == 0,
        options=moves,
    )
    root = Subtask(
        name="Root",
        children=(1, 2, 5),
        key=lambda s, pos: s % 6,
        key_size=6,
        cooperative=True,
    )
    return TaskGraph([root, idle_a, idle_b, left, right, leaf], root=0)


def _two_idles_run(general: bool, steps: int = 4000) -> tuple[list[int], list[dict[int, Any]]]:
    graph = _two_idles_graph()
    team = Team(graph, 2)
    agent_class = ReferenceAgent if general else HierarchicalAgent
    agents = [
        agent_class(
            graph,
            Tables(graph),
            Settings(
                epsilon=Constant(0.3), first_update="blend", evaluation_epsilon=0.01, planning=False
            ),
            np.random.default_rng(k),
            team=team,
            index=k,
        )
        for k in range(2)
    ]
    _prepare(agents, general)
    world = np.random.default_rng(11)
    states = [int(world.integers(12)) for _ in range(2)]
    actions = []
    for t in range(steps):
        k = t % 2
        action = agents[k].step(states[k], -1.0 - _action_cost(states[k]), float(t))
        actions.append(action)
        if world.random() < 0.5:
            states[k] = int(world.integers(12))  # else the state stays as it was
    return actions, _tables(agents)


def _action_cost(state: int) -> float:
    return (state % 4) / 4.0


def test_two_primitive_children_of_a_cooperative_root_and_an_initiable_leaf() -> None:
    # The root's fast step switches between its two primitive children (teammates must see
    # each switch, and only then may a kept view of the other go unrefreshed), and values
    # the leaf where it may start although it has terminated (there its value is 0, not
    # its best Q).
    fast = _two_idles_run(general=False)
    general = _two_idles_run(general=True)
    assert fast[0] == general[0]
    assert fast[1] == general[1]
    assert {0, 1, 2, 3} <= set(fast[0])
