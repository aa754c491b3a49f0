"""The AGV domain on the MAXQ core: the paper's Figure 5 task graph and its state abstractions.

Root -> DM1..DMn, DA1..DAn (and idle); DMi -> NavLoad, Load, NavPut_i, Put; DAi -> NavPick_i,
Pick, NavUnload, Unload; every Nav -> left, forward, right. Load and Pick are the primitive
load-i, Put and Unload the primitive unload (``fms.actions``).

A state is a tuple read off the plant at an AGV's decision point::

    (location, heading, load status, D1..Dn levels, P1..Pn levels, warehouse has 1..n, event)

``event`` is what the AGV's last primitive achieved: the load status it unloaded (i for part
i put into Di, n + i for assembly i delivered), else 0. It makes termination event-based, as
docs/model.md section 9.2 says: DMi ends when part i is put into Di.

Abstractions (docs/model.md section 9.3): navigation keys on the location alone (100 values);
DMi on location, load status, Di level and whether the warehouse holds part i
(100 x 9 x 4 x 2 = 7,200); DAi on location, load status and Pi level (100 x 9 x 4 = 3,600).
Root keys C(Root, s, DMi) and C(Root, s, DAi) on the child's variables but the location
(result-distribution irrelevance: they end at Di and Unload wherever they start), and
C(Root, s, idle) on the location and load status.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from fms.actions import Primitive, load_action
from fms.plant import Plant
from learners.maxq import Subtask, TaskGraph

AgvState = tuple[int, ...]


@dataclass(frozen=True)
class AgvGraph:
    """The AGV task graph for one plant, with the ids the dispatchers need.

    Attributes:
        graph: the task graph.
        n_types: number of part types.
        root, dm, da, nav: ids of Root, DMi, DAi (per type, 0-based) and the navigation
            subtasks by name.
    """

    graph: TaskGraph
    n_types: int
    root: int
    dm: tuple[int, ...]
    da: tuple[int, ...]
    nav: dict[str, int]


def state_layout(n: int) -> dict[str, int]:
    """Positions of the state tuple's fields for ``n`` part types."""
    return {
        "loc": 0,
        "heading": 1,
        "status": 2,
        "d": 3,
        "p": 3 + n,
        "w": 3 + 2 * n,
        "event": 3 + 3 * n,
    }


def levels(plant: Plant) -> tuple[int, ...]:
    """D1..Dn levels, P1..Pn levels and whether the warehouse holds each type."""
    return (
        *map(len, plant.input_buffer),
        *map(len, plant.output_buffer),
        *[1 if queue else 0 for queue in plant.warehouse],
    )


class Observer:
    """Builds AGV states, re-reading the buffers only when the plant says they changed."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.version = -1
        self.levels: tuple[int, ...] = ()

    def refresh(self) -> None:
        """Re-read the buffer levels and the warehouse."""
        self.version = self.plant.levels_version
        self.levels = levels(self.plant)

    def __call__(self, agv: int, event: int) -> AgvState:
        """The AGV's state tuple now (see the module docstring)."""
        plant = self.plant
        if plant.levels_version != self.version:
            self.refresh()
        return (
            plant.agv_location[agv],
            plant.agv_heading[agv],
            plant.agv_load[agv],
            *self.levels,
            event,
        )


def observe(plant: Plant, agv: int, event: int) -> AgvState:
    """The AGV's state tuple now (see the module docstring)."""
    return (
        plant.agv_location[agv],
        plant.agv_heading[agv],
        plant.agv_load[agv],
        *levels(plant),
        event,
    )


JOINT_CONTEXTS = ("same-task", "full")
"""How cooperative subtasks key their joint values on what the other agents do."""

ROOT_ABSTRACTIONS = ("paper", "located", "buffers")
"""What Root's completion values key on (``build_graph``)."""

TASK_ABSTRACTIONS = ("located", "end-state")
"""What the completion values of DMi and DAi key on (``build_graph``)."""


def legal_primitive(plant: Plant) -> Callable[[AgvState, int], bool]:
    """``legal(s, action)``: whether a primitive can act in s at all (as ``legal_only``)."""
    n = plant.n_types
    branch = plant.layout.branch
    load_node, unload_node = plant.load_node, plant.unload_node
    drop_at = {node: i for i, node in enumerate(plant.drop_nodes)}
    pick_at = {node: i for i, node in enumerate(plant.pick_nodes)}
    unload_code, load_code = int(Primitive.UNLOAD), int(Primitive.LOAD)

    def legal(s: AgvState, action: int) -> bool:
        if action < 3:
            return branch[s[0]][s[1]][action] >= 0
        if action == unload_code:
            status = s[2]
            if status == 0:
                return False
            return drop_at.get(s[0]) == status - 1 if status <= n else s[0] == unload_node
        if action >= load_code:
            i = action - load_code
            return s[2] == 0 and (s[0] == load_node or pick_at.get(s[0]) == i)
        return True  # idle

    return legal


def build_graph(
    plant: Plant,
    *,
    cooperative_root: bool,
    cooperative_nav: bool,
    joint: str = "same-task",
    legal_only: bool = True,
    share_navigation: bool = True,
    root_abstraction: str = "paper",
    task_abstraction: str = "located",
    lag_at_root: bool = False,
) -> AgvGraph:
    """The Figure 5 graph for ``plant``'s layout and capacities.

    Args:
        plant: the plant the graph will drive (stations, capacities, branches).
        cooperative_root: Root is a cooperative subtask (Cooperative HRL).
        cooperative_nav: the navigation subtasks are cooperative too, their joint context
            being the other agents' navigation subtasks (the paper's Figure 10).
        joint: ``"full"`` keys joint values on the ordered tuple of the other agents'
            subtasks (the paper's C(i, s, a^1..a^n)); ``"same-task"`` on how many other
            agents are running the very subtask being valued (the child at Root, the
            navigation subtask itself at a navigation node): the agents are homogeneous,
            so who does what matters less than whether someone already serves this request.
        legal_only: offer load and unload only where they can act (load-i at the warehouse
            or Pi while empty, unload while loaded at the drop point of the load) and moves
            only along existing branches; without it the learners try them anywhere and
            learn the failures' penalty. Either way the plant itself enforces every rule.
        root_abstraction: what Root's completion values key on (``ROOT_ABSTRACTIONS``).
        task_abstraction: what DMi's and DAi's key on (``TASK_ABSTRACTIONS``).
        lag_at_root: the state carries one more field after the event, the part type that
            lags the demanded mix most (``learners.agv_reward``), and the subtasks whose
            rewards it weighs key on it too (``_key_on_the_lagging_type``).
    """
    if joint not in JOINT_CONTEXTS:
        raise ValueError(f"joint must be one of {', '.join(JOINT_CONTEXTS)} (got {joint!r})")
    if root_abstraction not in ROOT_ABSTRACTIONS:
        raise ValueError(
            f"root_abstraction must be one of {', '.join(ROOT_ABSTRACTIONS)} "
            f"(got {root_abstraction!r})"
        )
    if task_abstraction not in TASK_ABSTRACTIONS:
        raise ValueError(
            f"task_abstraction must be one of {', '.join(TASK_ABSTRACTIONS)} "
            f"(got {task_abstraction!r})"
        )
    located = task_abstraction == "located"
    same_task = joint == "same-task"
    n_agents = plant.n_agvs
    # Filled once the graph exists: subtask id -> index in its level's U set.
    members: dict[int, int] = {}
    n = plant.n_types
    n_nodes = len(plant.layout.node_ids)
    statuses = 2 * n + 1
    cap_in = plant.input_capacity
    cap_out = plant.output_capacity
    branch = plant.layout.branch
    load_node, unload_node = plant.load_node, plant.unload_node
    drop, pick = plant.drop_nodes, plant.pick_nodes
    fields = state_layout(n)
    D, P, W, EV = fields["d"], fields["p"], fields["w"], fields["event"]

    tasks: list[Subtask] = []

    def add(task: Subtask) -> int:
        tasks.append(task)
        return len(tasks) - 1

    # Ids are assigned in this order: Root first (it must be id 0), then the rest.
    tasks.append(Subtask(name="Root", children=()))  # children filled in below

    # --- primitives
    def move_key(s: AgvState, pos: int) -> int:
        return 0  # every move earns the step reward; nothing in s changes that

    moves = tuple(
        add(Subtask(name=name, action=int(code), key=move_key))
        for name, code in (
            ("left", Primitive.LEFT),
            ("forward", Primitive.FORWARD),
            ("right", Primitive.RIGHT),
        )
    )

    def unload_key(s: AgvState, pos: int) -> int:
        status = s[2]
        room = 0
        if 1 <= status <= n:
            room = 1 if s[D + status - 1] < cap_in else 0
        return (s[0] * statuses + status) * 2 + room

    unload = add(
        Subtask(
            name="unload",
            action=int(Primitive.UNLOAD),
            key=unload_key,
            key_size=n_nodes * statuses * 2,
        )
    )
    idle = add(Subtask(name="idle", action=int(Primitive.IDLE)))

    def make_load_key(i: int) -> Callable[[AgvState, int], int]:
        def key(s: AgvState, pos: int) -> int:
            return ((s[0] * statuses + s[2]) * 2 + s[W + i]) * 2 + (1 if s[P + i] else 0)

        return key

    loads = tuple(
        add(
            Subtask(
                name=f"load-{i + 1}",
                action=load_action(i + 1),
                key=make_load_key(i),
                key_size=n_nodes * statuses * 4,
            )
        )
        for i in range(n)
    )

    # --- navigation
    def nav_key(s: AgvState, pos: int) -> int:
        # Moves are relative to the heading, so the location alone is not Markov for
        # navigation: where a junction is entered from two sides, "forward" leads to two
        # different places. Location and heading together are.
        return s[0] * 4 + s[1]

    # Per location and heading, the moves that have a branch: one lookup per decision.
    moves_at = [
        [tuple(pos for pos in range(3) if branch[node][heading][pos] >= 0) for heading in range(4)]
        for node in range(n_nodes)
    ]

    def move_options(s: AgvState) -> tuple[int, ...]:
        return moves_at[s[0]][s[1]]

    def make_nav(name: str, target: int) -> int:
        def terminated(s: AgvState) -> bool:
            return s[0] == target

        own_id = len(tasks)

        def same_nav(pos: int, others: tuple[int, ...]) -> int:
            return others.count(members[own_id])

        return add(
            Subtask(
                name=name,
                children=moves,
                key=nav_key,
                key_size=n_nodes * 4,
                terminated=terminated,
                terminated_by_key=True,  # the location is in the key
                options=move_options if legal_only else None,
                cooperative=cooperative_nav,
                joint_depth=2 if cooperative_nav else None,
                joint_key=same_nav if cooperative_nav and same_task else None,
                joint_size=n_agents if same_task else 0,
            )
        )

    nav = {
        "NavLoad": make_nav("NavLoad", load_node),
        "NavUnload": make_nav("NavUnload", unload_node),
    }
    for i in range(n):
        nav[f"NavPut{i + 1}"] = make_nav(f"NavPut{i + 1}", drop[i])
        nav[f"NavPick{i + 1}"] = make_nav(f"NavPick{i + 1}", pick[i])
    if share_navigation and not cooperative_nav:
        for nav_id in nav.values():
            others = tuple(other for other in nav.values() if other != nav_id)
            tasks[nav_id] = replace(tasks[nav_id], shares_with=others)

    # --- DMi and DAi
    def make_dm(i: int) -> int:
        part = i + 1

        def dm_available(s: AgvState, pos: int) -> bool:
            if pos == 1:  # load part i
                return s[0] == load_node and s[2] == 0
            if pos == 3:  # put it into Di
                return s[0] == drop[i] and s[2] == part
            return True

        def can_go_on(s: AgvState) -> bool:
            status = s[2]
            if status == part:
                return not (s[0] == drop[i] and s[D + i] >= cap_in)
            return status == 0 and s[W + i] == 1 and s[D + i] < cap_in

        def terminated(s: AgvState) -> bool:
            # s[EV] == part, or not can_go_on(s), written out: it runs after every primitive.
            if s[EV] == part:
                return True
            status = s[2]
            if status == part:
                return s[0] == drop[i] and s[D + i] >= cap_in
            return not (status == 0 and s[W + i] == 1 and s[D + i] < cap_in)

        def key(s: AgvState, pos: int) -> int:
            return ((s[0] * statuses + s[2]) * (cap_in + 1) + s[D + i]) * 2 + s[W + i]

        def end_state_key(s: AgvState, pos: int) -> int:
            # Every child of DMi ends at a fixed place (Load, Di), so what follows it does
            # not depend on where it started: the location is dropped.
            return (s[2] * (cap_in + 1) + s[D + i]) * 2 + s[W + i]

        return add(
            Subtask(
                name=f"DM{part}",
                children=(nav["NavLoad"], loads[i], nav[f"NavPut{part}"], unload),
                key=key if located else end_state_key,
                key_size=(n_nodes if located else 1) * statuses * (cap_in + 1) * 2,
                terminated=terminated,
                initiable=can_go_on,
                available=dm_available if legal_only else None,
            )
        )

    def make_da(i: int) -> int:
        carried = n + i + 1

        def da_available(s: AgvState, pos: int) -> bool:
            if pos == 1:  # pick the assembly at Pi
                return s[0] == pick[i] and s[2] == 0
            if pos == 3:  # unload it at Unload
                return s[0] == unload_node and s[2] == carried
            return True

        def can_go_on(s: AgvState) -> bool:
            status = s[2]
            return status == carried or (status == 0 and s[P + i] > 0)

        def terminated(s: AgvState) -> bool:
            # s[EV] == carried, or not can_go_on(s), written out.
            if s[EV] == carried:
                return True
            status = s[2]
            return not (status == carried or (status == 0 and s[P + i] > 0))

        def key(s: AgvState, pos: int) -> int:
            return (s[0] * statuses + s[2]) * (cap_out + 1) + s[P + i]

        def end_state_key(s: AgvState, pos: int) -> int:
            # Every child of DAi ends at a fixed place (Pi, Unload): see make_dm.
            return s[2] * (cap_out + 1) + s[P + i]

        return add(
            Subtask(
                name=f"DA{i + 1}",
                children=(nav[f"NavPick{i + 1}"], loads[i], nav["NavUnload"], unload),
                key=key if located else end_state_key,
                key_size=(n_nodes if located else 1) * statuses * (cap_out + 1),
                terminated=terminated,
                initiable=can_go_on,
                available=da_available if legal_only else None,
            )
        )

    dm = tuple(make_dm(i) for i in range(n))
    da = tuple(make_da(i) for i in range(n))
    root_children = (*dm, *da, idle)

    def same_child(pos: int, others: tuple[int, ...]) -> int:
        # idle is not in U_root: its completion does not depend on who idles.
        member = members.get(root_children[pos])
        return others.count(member) if member is not None else 0

    n_levels = (cap_in + 1) ** n * (cap_out + 1) ** n * 2**n

    def levels_code(s: AgvState) -> int:
        code = 0
        for level in s[D : D + n]:
            code = code * (cap_in + 1) + level
        for level in s[P : P + n]:
            code = code * (cap_out + 1) + level
        for flag in s[W : W + n]:
            code = code * 2 + flag
        return code

    if root_abstraction == "paper":

        def root_key(s: AgvState, pos: int) -> int:
            # Result-distribution irrelevance (Dietterich): DMi ends at Di and DAi at Unload
            # wherever it started, so what follows it does not depend on the location it
            # starts from; the status and the child's own buffer remain. After idle the AGV
            # is where it was, so that completion keeps the location.
            if pos < n:
                return (s[2] * (cap_in + 1) + s[D + pos]) * 2 + s[W + pos]
            if pos < 2 * n:
                return s[2] * (cap_out + 1) + s[P + pos - n]
            return s[0] * statuses + s[2]

        root_size = max(n_nodes * statuses, statuses * (cap_in + 1) * 2, statuses * (cap_out + 1))
    elif root_abstraction == "located":

        def root_key(s: AgvState, pos: int) -> int:
            # The paper's variables plus the location for every child: the completion value
            # is discounted back to the child's start, so how far that start is from the
            # child's end matters even where the end state does not depend on it.
            if pos < n:
                return ((s[0] * statuses + s[2]) * (cap_in + 1) + s[D + pos]) * 2 + s[W + pos]
            if pos < 2 * n:
                return (s[0] * statuses + s[2]) * (cap_out + 1) + s[P + pos - n]
            return s[0] * statuses + s[2]

        root_size = n_nodes * statuses * max((cap_in + 1) * 2, cap_out + 1)
    else:  # "buffers"

        def root_key(s: AgvState, pos: int) -> int:
            # Every buffer level and warehouse flag with the status, for every child: what
            # follows a child depends on the whole plant at its end, which the plant at its
            # start predicts; the location is left out, as in the paper.
            return s[2] * n_levels + levels_code(s)

        root_size = statuses * n_levels

    tasks[0] = Subtask(
        name="Root",
        children=root_children,
        key=root_key,
        key_size=root_size,
        cooperative=cooperative_root,
        joint_key=same_child if cooperative_root and same_task else None,
        joint_size=n_agents if same_task else 0,
        # The paper's U_root: DM1..DMn and DA1..DAn. idle (our addition) is left out, so a
        # teammate that idles is seen running none of U_root, which at Root says exactly
        # that it idles. Measured: with idle in U_root, idle's completion values split by
        # how many teammates idle and coop-hrl learned less well online.
        joint_members=(*dm, *da),
        key_per_child=root_abstraction != "buffers",
    )
    if lag_at_root:
        _key_on_the_lagging_type(tasks, n, EV + 1)
    graph = TaskGraph(tasks, root=0)
    for level_members in graph.joint_values.values():
        members.update(level_members)
    return AgvGraph(graph=graph, n_types=n, root=0, dm=dm, da=da, nav=nav)


def _key_on_the_lagging_type(tasks: list[Subtask], n: int, lag: int) -> None:
    """Under the mix reward (``learners.agv_reward``) the value of serving type i depends on
    whether i lags the demanded mix most, state field ``lag``: every subtask whose values hold
    the weighted rewards keys on it. Root, DMi and DAi on whether the type they serve (at
    Root: the child's) is the lagging one, load-i likewise, unload on whether the load it
    puts down is; navigation earns step rewards only and stays as it is."""

    def flagged(task: Subtask, lagging: Callable[[AgvState, int], bool]) -> Subtask:
        plain = task.key

        def key(s: AgvState, pos: int) -> int:
            return plain(s, pos) * 2 + lagging(s, pos)

        return replace(task, key=key, key_size=task.key_size * 2)

    for t, task in enumerate(tasks):
        name = task.name
        if name == "Root":
            if task.key_per_child:
                tasks[t] = flagged(task, lambda s, pos: pos < 2 * n and s[lag] == pos % n)
            else:  # one key for every child: the lagging type itself
                plain_root = task.key

                def root_key(
                    s: AgvState, pos: int, plain: Callable[[AgvState, int], int] = plain_root
                ) -> int:
                    return plain(s, pos) * n + s[lag]

                tasks[t] = replace(task, key=root_key, key_size=task.key_size * n)
        elif name.startswith(("DM", "DA", "load-")):
            served = int(name[5:] if name.startswith("load-") else name[2:]) - 1

            def serves_lagging(s: AgvState, pos: int, i: int = served) -> bool:
                return bool(s[lag] == i)

            tasks[t] = flagged(task, serves_lagging)
        elif name == "unload":
            tasks[t] = flagged(task, lambda s, pos: s[2] != 0 and (s[2] - 1) % n == s[lag])
