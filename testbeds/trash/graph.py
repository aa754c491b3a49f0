"""The trash collection task's task graph on the MAXQ core: the paper's Figure 1, its states.

Root -> CollectT1, CollectT2; CollectTk -> NavTk, pick, NavDump, put; every Nav -> the twelve
navigation behaviours of ``testbeds.trash.world`` (find wall N/E/S/W, align left/right, follow
wall, exit door, enter door, corridor north/south, corridor move). In Cooperative HRL Root is
cooperative and U_root = {CollectT1, CollectT2}: a robot's completion values at Root are
joint, over what the other robot is collecting now.

The state is a robot's view, an int below 1,116 (``testbeds.trash.world.TrashWorld.view``):
``location * 9 + T1 status * 3 + T2 status``. Abstractions (docs/trash.md section 5):
navigation keys on the location alone (124); CollectTk on the location and can k's status
(124 x 3); Root on the two statuses (9), leaving out the location (result-distribution
irrelevance: a CollectTk that runs to its end ends at the Dump wherever it started).

The learners on this graph are ``testbeds.trash.learners``; the world is
``testbeds.trash.world``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from learners.maxq import Subtask, TaskGraph, Team
from testbeds.trash.world import (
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
    positions = {int(action): pos for pos, action in enumerate(MOVES)}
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
            shares_with=(
                tuple(other for other in nav_ids if other != nav_id) if share_navigation else ()
            ),
        )

    for can, collect_id in enumerate(collect_ids):
        tasks[collect_id] = _collect(
            can,
            children=(nav_ids[can], pick, nav_ids[2], put),
            can_class=can_class[can],
            dump_class=dump_class,
            legal_only=legal_only,
            capacity=world.capacity,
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
    can: int,
    *,
    children: tuple[int, ...],
    can_class: int,
    dump_class: int,
    legal_only: bool,
    capacity: int,
) -> Subtask:
    """CollectTk: navigate to the can, pick, navigate to the Dump, put; done when can k's
    trash is gone (in the Dump, or taken by the other robot)."""
    divisor = 3 if can == 0 else 1
    other = 1 if can == 0 else 3  # the other can's status digit

    def collected(view: int) -> bool:
        return (view // divisor) % 3 == GONE

    def key(view: int, pos: int) -> int:
        return (view // 9) * 3 + (view // divisor) % 3

    def available(view: int, pos: int) -> bool:
        if not legal_only or pos in (0, 2):  # the navigations
            return True
        if pos == 1:  # pick, at the can while its trash is there and the robot has room
            full = capacity == 1 and (view // other) % 3 == CARRIED
            return view // 36 == can_class and (view // divisor) % 3 == AT_CAN and not full
        return view // 36 == dump_class and (view // divisor) % 3 == CARRIED  # put

    return Subtask(
        name=f"Collect{CAN_NAMES[can]}",
        children=children,
        key=key,
        key_size=COLLECT_KEYS,
        terminated=collected,
        available=available,
    )


def value_counts(
    graph: TaskGraph, n_agents: int = 1, *, communication: bool = False
) -> dict[str, int]:
    """How many values one agent's tables can hold, per kind: ``v`` (primitives' V),
    ``c`` (composite subtasks' C, joint ones over every context; with the communication
    level a cooperative subtask also holds its own, selfish C), and ``total``."""
    team = Team(graph, n_agents) if graph.joint_values else None
    v = sum(task.key_size for task in graph.subtasks if task.primitive)
    c = 0
    for task_id, task in enumerate(graph.subtasks):
        if task.primitive:
            continue
        contexts = team.context_size(task_id) if task.cooperative and team is not None else 1
        c += task.key_size * contexts * len(task.children)
        if task.cooperative and communication:
            c += task.key_size * len(task.children)
    return {"v": v, "c": c, "total": v + c}


PAPER_COUNTS = {
    "states_single_agent": 1116,
    "states_flat_two_robots": 124 * 124 * 4 * 4,
}
"""The only counts the paper gives for this task (Section 4.1): 124 x 3 x 3 = 1,116 states
for one robot, 124 x 124 x 4 x 4 (about 240,000) for the flat two-robot state."""


def counts(scenario: Any) -> dict[str, int]:
    """A robot's locations and views as the learners see them (``testbeds.trash.world``,
    docs/trash.md), and the flat state of every robot of the scenario: the counts
    ``fms-bench reproduce`` sets beside the paper's."""
    robots = len(scenario.robots.start)
    return {
        "robot locations": N_LOCATIONS,
        "single-agent states": N_VIEWS,
        # Flat: every robot's location, and each can's trash at the can, on one of the
        # robots, or in the Dump.
        "two-robot flat states": N_LOCATIONS**robots * (robots + 2) ** N_CANS,
    }
