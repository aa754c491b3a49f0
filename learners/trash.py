"""The trash collection task on the MAXQ core: the paper's Figure 1 task graph and learners.

Root -> CollectT1, CollectT2; CollectTk -> NavTk, pick, NavDump, put; every Nav -> the twelve
navigation behaviours of ``testbeds.trash`` (find wall N/E/S/W, align left/right, follow
wall, exit door, enter door, corridor north/south, corridor move). In Cooperative HRL Root is
cooperative and U_root = {CollectT1, CollectT2}: a robot's completion values at Root are
joint, over what the other robot is collecting now.

The state is a robot's view, an int below 1,116 (``testbeds.trash.TrashWorld.view``):
``location * 9 + T1 status * 3 + T2 status``. Abstractions (docs/trash.md section 4):
navigation keys on the location alone (124); CollectTk on the location and can k's status
(124 x 3); Root on the two statuses (9), leaving out the location (result-distribution
irrelevance: a CollectTk that runs to its end ends at the Dump wherever it started).

Learners (``TrashLearner``): ``single`` (one robot does it all, from the middle of Room 1),
``selfish`` (two robots, each its own hierarchy, blind to the other), ``coop`` (Cooperative
HRL), and ``flat`` (one robot, flat Q-learning over the 1,116 views and the fourteen
behaviours).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from learners.flatq import FlatQ
from learners.maxq import HierarchicalAgent, Settings, Subtask, Tables, TaskGraph, Team
from testbeds.trash import (
    ACTION_NAMES,
    AT_CAN,
    CARRIED,
    GONE,
    MOVES,
    N_CANS,
    N_LOCATIONS,
    N_VIEWS,
    Action,
    TrashWorld,
    legal_moves_by_location,
)

ROOT_KEYS = 9
COLLECT_KEYS = N_LOCATIONS * 3
CAN_NAMES = ("T1", "T2")


def location_of(view: int) -> int:
    """The robot location (class x heading) in a view."""
    return view // 9


def status_of(view: int, can: int) -> int:
    """Can ``can``'s trash in a view: ``AT_CAN``, ``CARRIED`` or ``GONE``."""
    return (view // 3) % 3 if can == 0 else view % 3


@dataclass(frozen=True)
class TrashGraph:
    """The Figure 1 task graph for one world, with the ids the learners need.

    Attributes:
        graph: the task graph.
        root: Root's id.
        collect: CollectT1's and CollectT2's ids.
        nav: NavT1's, NavT2's and NavDump's ids.
    """

    graph: TaskGraph
    root: int
    collect: tuple[int, int]
    nav: tuple[int, int, int]


def build_graph(
    world: TrashWorld,
    *,
    cooperative_root: bool = False,
    legal_only: bool = True,
    share_navigation: bool = True,
) -> TrashGraph:
    """The Figure 1 graph with the abstractions of the module docstring.

    Args:
        world: the world (where the cans and the Dump are, which behaviours act where).
        cooperative_root: Root keeps joint completion values over the other robot's
            CollectTk (Cooperative HRL).
        legal_only: offer a behaviour only where it acts (navigation behaviours by location,
            pick at the subtask's can while its trash is there, put at the Dump while
            carrying it); otherwise every behaviour everywhere (one that cannot act costs a
            step and changes nothing).
        share_navigation: every navigation behaviour updates all three Nav subtasks'
            completion values (all-goals updating, ``learners.maxq.Subtask.shares_with``):
            the moves do not depend on where the robot is going.
    """
    layout = world.layout
    can_class = tuple(world.location_class(*cell) for cell in layout.cans)
    dump_class = world.location_class(*layout.dump)
    legal = legal_moves_by_location(world)
    n_moves = len(MOVES)
    positions = {action: pos for pos, action in enumerate(MOVES)}
    # Per location, the positions of the navigation children that act there.
    move_options = tuple(
        tuple(positions[a] for a in legal[loc]) if legal_only else tuple(range(n_moves))
        for loc in range(N_LOCATIONS)
    )

    tasks: list[Subtask] = [Subtask(name="Root")]  # completed below
    collect_ids = (1, 2)
    nav_ids = (3, 4, 5)
    tasks.extend([Subtask(name="CollectT1"), Subtask(name="CollectT2")])
    tasks.extend([Subtask(name="NavT1"), Subtask(name="NavT2"), Subtask(name="NavDump")])
    first_move = len(tasks)

    def location_key(view: int, pos: int) -> int:
        return view // 9

    for action in MOVES:
        tasks.append(
            Subtask(
                name=ACTION_NAMES[action],
                action=int(action),
                key=location_key,
                key_size=N_LOCATIONS,
            )
        )
    pick = len(tasks)
    tasks.append(Subtask(name="pick", action=int(Action.PICK)))
    put = len(tasks)
    tasks.append(Subtask(name="put", action=int(Action.PUT)))
    move_ids = tuple(range(first_move, first_move + n_moves))

    def nav_options(view: int) -> Sequence[int]:
        return move_options[view // 9]

    for k, (nav_id, target) in enumerate(zip(nav_ids, (*can_class, dump_class), strict=True)):

        def arrived(view: int, target: int = target) -> bool:
            return view // 36 == target

        tasks[nav_id] = Subtask(
            name=("NavT1", "NavT2", "NavDump")[k],
            children=move_ids,
            key=location_key,
            key_size=N_LOCATIONS,
            terminated=arrived,
            options=nav_options,
            shares_with=tuple(other for other in nav_ids if other != nav_id),
        )

    for can, collect_id in enumerate(collect_ids):
        tasks[collect_id] = _collect(
            can,
            children=(nav_ids[can], pick, nav_ids[2], put),
            can_class=can_class[can],
            dump_class=dump_class,
            legal_only=legal_only,
        )

    def root_key(view: int, pos: int) -> int:
        return view % 9

    tasks[0] = Subtask(
        name="Root",
        children=collect_ids,
        key=root_key,
        key_size=ROOT_KEYS,
        cooperative=cooperative_root,
    )
    return TrashGraph(graph=TaskGraph(tasks, root=0), root=0, collect=collect_ids, nav=nav_ids)


def _collect(
    can: int, *, children: tuple[int, ...], can_class: int, dump_class: int, legal_only: bool
) -> Subtask:
    """CollectTk: navigate to the can, pick, navigate to the Dump, put; done when can k's
    trash is gone (in the Dump, or taken by the other robot)."""
    divisor = 3 if can == 0 else 1

    def collected(view: int) -> bool:
        return (view // divisor) % 3 == GONE

    def key(view: int, pos: int) -> int:
        return (view // 9) * 3 + (view // divisor) % 3

    def available(view: int, pos: int) -> bool:
        if not legal_only or pos in (0, 2):  # the navigations
            return True
        if pos == 1:  # pick, at the can while its trash is there
            return view // 36 == can_class and (view // divisor) % 3 == AT_CAN
        return view // 36 == dump_class and (view // divisor) % 3 == CARRIED  # put

    return Subtask(
        name=f"Collect{CAN_NAMES[can]}",
        children=children,
        key=key,
        key_size=COLLECT_KEYS,
        terminated=collected,
        available=available,
    )


def value_counts(graph: TaskGraph, n_agents: int = 1) -> dict[str, int]:
    """How many values one agent's tables can hold, per kind: ``v`` (primitives' V),
    ``c`` (composite subtasks' C, joint ones over every context), and ``total``."""
    team = Team(graph, n_agents) if graph.joint_values else None
    v = sum(task.key_size for task in graph.subtasks if task.primitive)
    c = 0
    for task_id, task in enumerate(graph.subtasks):
        if task.primitive:
            continue
        contexts = team.context_size(task_id) if task.cooperative and team is not None else 1
        c += task.key_size * contexts * len(task.children)
    return {"v": v, "c": c, "total": v + c}


MODES = ("single", "selfish", "coop", "flat")
"""The trash learners: single-agent HRL, selfish HRL, Cooperative HRL, flat Q (one robot)."""

PAPER_COUNTS = {
    "states_single_agent": 1116,
    "states_flat_two_robots": 124 * 124 * 4 * 4,
}
"""The only counts the paper gives for this task (Section 4.1): 124 x 3 x 3 = 1,116 states
for one robot, 124 x 124 x 4 x 4 (about 240,000) for the flat two-robot state."""


class HrlTeam:
    """A ``testbeds.trash.TeamController`` of MAXQ agents, one per robot.

    Args:
        graph: the task graph (cooperative Root for Cooperative HRL).
        settings: the agents' learning settings (shared: evaluation switches all).
        rng: the team's stream; each agent gets its own child stream.
        n_robots: robots driven.
    """

    def __init__(
        self, graph: TaskGraph, settings: Settings, rng: np.random.Generator, n_robots: int
    ) -> None:
        self.graph = graph
        self.settings = settings
        team = Team(graph, n_robots) if graph.joint_values else None
        self.agents = [
            HierarchicalAgent(graph, Tables(graph), settings, stream, team=team, index=k)
            for k, stream in enumerate(rng.spawn(n_robots))
        ]

    def act(self, robot: int, view: int, reward: float, now: float) -> int:
        """The robot's agent learns from its last behaviour and chooses the next."""
        return self.agents[robot].step(view, reward, now)

    def finish(self, robot: int, view: int, reward: float, now: float, terminal: bool) -> None:
        """The robot's episode is over (done or cut)."""
        self.agents[robot].finish(view, reward, now, terminal)


class FlatTeam:
    """A ``testbeds.trash.TeamController`` of one flat Q-learner driving one robot.

    Args:
        world: the world (for which behaviours act where, if ``legal_only``).
        alpha, epsilon, gamma: FlatQ's settings (schedules for the first two).
        rng: the learner's stream.
        legal_only: offer only behaviours that act in the view.
    """

    def __init__(
        self,
        world: TrashWorld,
        *,
        alpha: object,
        epsilon: object,
        gamma: float,
        rng: np.random.Generator,
        legal_only: bool,
    ) -> None:
        legal = legal_moves_by_location(world)
        can_class = tuple(world.location_class(*cell) for cell in world.layout.cans)
        dump_class = world.location_class(*world.layout.dump)
        options: list[frozenset[int]] = []
        for view in range(N_VIEWS):
            loc = view // 9
            acts = set(legal[loc])
            statuses = [status_of(view, k) for k in range(N_CANS)]
            if any(loc // 4 == can_class[k] and statuses[k] == AT_CAN for k in range(N_CANS)):
                acts.add(Action.PICK)
            if loc // 4 == dump_class and CARRIED in statuses:
                acts.add(Action.PUT)
            options.append(frozenset(int(a) for a in acts))
        table = tuple(options)

        def available(state: tuple[int], action: int) -> bool:
            return action in table[state[0]]

        self.q = FlatQ(
            n_actions=len(Action),
            alpha=alpha,  # type: ignore[arg-type]
            epsilon=epsilon,  # type: ignore[arg-type]
            gamma=gamma,
            rng=rng,
            available=available if legal_only else None,
        )

    def act(self, robot: int, view: int, reward: float, now: float) -> int:
        """Q-learning's step on the view."""
        return self.q.step((view,), reward, now)

    def finish(self, robot: int, view: int, reward: float, now: float, terminal: bool) -> None:
        """The episode is over."""
        self.q.finish(reward, now, terminal=terminal)
