"""The trash collection task on the MAXQ core: the paper's Figure 1 task graph and learners.

Root -> CollectT1, CollectT2; CollectTk -> NavTk, pick, NavDump, put; every Nav -> the twelve
navigation behaviours of ``testbeds.trash`` (find wall N/E/S/W, align left/right, follow
wall, exit door, enter door, corridor north/south, corridor move). In Cooperative HRL Root is
cooperative and U_root = {CollectT1, CollectT2}: a robot's completion values at Root are
joint, over what the other robot is collecting now.

The state is a robot's view, an int below 1,116 (``testbeds.trash.TrashWorld.view``):
``location * 9 + T1 status * 3 + T2 status``. Abstractions (docs/trash.md section 5):
navigation keys on the location alone (124); CollectTk on the location and can k's status
(124 x 3); Root on the two statuses (9), leaving out the location (result-distribution
irrelevance: a CollectTk that runs to its end ends at the Dump wherever it started).

Learners: ``TrashHRL`` in modes ``single`` (one robot does it all, from the middle of
Room 1), ``selfish`` (two robots, each its own hierarchy, blind to the other), ``coop``
(Cooperative HRL) and ``com-coop`` (COM-Cooperative HRL: the Figure 11 graph's communication
level at Root, the core's ``Settings.communication``); ``TrashFlatQ``, one robot learning
flat Q over the 1,116 views and the fourteen behaviours. They are the controllers of
``testbeds.trash_testbed``: ``bind(world, rng)``, ``act``, ``finish``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learners.flatq import FlatQ
from learners.maxq import (
    COMMUNICATION,
    HierarchicalAgent,
    Settings,
    Subtask,
    Tables,
    TaskGraph,
    Team,
    communication_stats,
)
from learners.policy import (
    PolicyError,
    load_team_tables,
    read_policy,
    save_team_tables,
    write_policy,
)
from learners.schedules import Schedule, make_schedule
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


MODES = ("single", "selfish", "coop", "com-coop")
"""The hierarchical trash learners: single-agent HRL (one robot), selfish HRL, Cooperative
HRL, COM-Cooperative HRL (the communication level of the Figure 11 graph at Root)."""

DEFAULT_EPSILON: dict[str, Any] = {"kind": "divide-by-self", "start": 0.2, "every": 5000.0}
"""Exploration: 0.2, then x <- x / (1 + x) every 5,000 steps (the paper's taxi rule; the
paper gives no settings for this task, docs/trash.md section 5)."""

PAPER_COUNTS = {
    "states_single_agent": 1116,
    "states_flat_two_robots": 124 * 124 * 4 * 4,
}
"""The only counts the paper gives for this task (Section 4.1): 124 x 3 x 3 = 1,116 states
for one robot, 124 x 124 x 4 x 4 (about 240,000) for the flat two-robot state."""


def _schedule(name: str, spec: Any, low: float, high: float | None) -> Schedule:
    try:
        schedule = make_schedule(spec)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: {error}") from None
    start = schedule.value(0.0)
    if not (start >= low and (high is None or start <= high)):
        bounds = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise ValueError(f"{name} must be {bounds} (got {start})")
    return schedule


def _number(name: str, value: Any, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
        raise ValueError(f"{name} must be a number in [{low}, {high}] (got {value!r})")
    return float(value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false (got {value!r})")
    return value


class TrashHRL:
    """Hierarchical learners on the trash task, one agent per robot, each with its own tables.

    The controller protocol of ``testbeds.trash_testbed``: ``bind(world, rng)``, then
    ``act`` and ``finish`` (``testbeds.trash.TeamController``).

    Args:
        mode: ``"single"`` (one robot, from the scenario's ``robots.single_start``),
            ``"selfish"`` (every robot its own hierarchy, blind to the others), ``"coop"``
            (Cooperative HRL: Root cooperative, what the other robot collects known for
            free), ``"com-coop"`` (COM-Cooperative HRL: the communication level at Root,
            ``learners.maxq.Settings.communication``).
        alpha: learning rate, a number or a schedule table.
        epsilon: exploration, a number or a schedule table (default ``DEFAULT_EPSILON``).
        gamma: discount per behaviour.
        legal_only: offer behaviours only where they act (``build_graph``).
        share_navigation: all-goals updating of the navigation subtasks (``build_graph``).
        first_update: ``"target"`` or ``"blend"`` (``learners.maxq.Settings``).
        evaluation_epsilon: the exploration left in evaluation.
        comm_cost: com-coop only: the price of one communication (>= 0).
        communicate: com-coop only: ``"learned"``, ``"always"`` or ``"never"``.
    """

    testbed = "trash"  # the testbed it runs on; the plant refuses it by this

    def __init__(
        self,
        *,
        mode: str = "coop",
        alpha: Any = 0.5,
        epsilon: Any = None,
        gamma: float = 1.0,
        legal_only: bool = True,
        share_navigation: bool = True,
        first_update: str = "target",
        evaluation_epsilon: float = 0.01,
        comm_cost: float = 0.0,
        communicate: str = "learned",
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)} (got {mode!r})")
        comm = _number("comm_cost", comm_cost, 0.0, float("inf"))
        if mode != "com-coop" and (comm != 0.0 or communicate != "learned"):
            raise ValueError(
                f"comm_cost and communicate are settings of com-coop-hrl, not {mode}-hrl"
            )
        if communicate not in COMMUNICATION[1:]:
            allowed = ", ".join(COMMUNICATION[1:])
            raise ValueError(f"communicate must be one of {allowed} (got {communicate!r})")
        self.mode = mode
        self.single_robot = mode == "single"
        self.legal_only = _flag("legal_only", legal_only)
        self.share_navigation = _flag("share_navigation", share_navigation)
        self.settings = Settings(
            alpha=_schedule("alpha", alpha, 0.0, 1.0),
            epsilon=_schedule("epsilon", DEFAULT_EPSILON if epsilon is None else epsilon, 0, None),
            gamma=_number("gamma", gamma, 0.0, 1.0),
            first_update=first_update,
            evaluation_epsilon=_number("evaluation_epsilon", evaluation_epsilon, 0.0, 1.0),
            communication=communicate if mode == "com-coop" else "free",
            comm_cost=comm,
        )
        self.config = {
            "mode": mode,
            "alpha": alpha,
            "epsilon": DEFAULT_EPSILON if epsilon is None else epsilon,
            "gamma": gamma,
            "legal_only": legal_only,
            "share_navigation": share_navigation,
            "first_update": first_update,
            "evaluation_epsilon": evaluation_epsilon,
            "comm_cost": comm_cost,
            "communicate": communicate,
        }
        self.agents: list[HierarchicalAgent] = []
        self._loaded: dict[str, np.ndarray] | None = None
        self._policy_path: Path | None = None

    @property
    def evaluating(self) -> bool:
        """Whether the agents act (nearly) greedily and learn nothing."""
        return not self.settings.learning

    def bind(self, world: TrashWorld, rng: np.random.Generator) -> None:
        """The Figure 1 graph for ``world`` and one agent per robot, each its own stream."""
        self.graph = build_graph(
            world,
            cooperative_root=self.mode in ("coop", "com-coop"),
            legal_only=self.legal_only,
            share_navigation=self.share_navigation,
        ).graph
        n = world.n_robots
        team = Team(self.graph, n) if self.graph.joint_values else None
        self.agents = [
            HierarchicalAgent(
                self.graph, Tables(self.graph), self.settings, stream, team=team, index=k
            )
            for k, stream in enumerate(rng.spawn(n))
        ]
        self._steps = [agent.step for agent in self.agents]
        if self._loaded is not None:
            self._apply_policy(self._loaded)

    def act(self, robot: int, view: int, reward: float, now: float) -> int:
        """The robot's agent learns from its last behaviour and chooses the next."""
        return self._steps[robot](view, reward, now)

    def finish(self, robot: int, view: int, reward: float, now: float, terminal: bool) -> None:
        """The robot's episode is over (its task done, or cut)."""
        self.agents[robot].finish(view, reward, now, terminal)

    # --------------------------------------------------------------- runner hooks

    def set_evaluation(self, on: bool) -> None:
        """Evaluation: act (nearly) greedily, learn nothing."""
        self.settings.learning = not on
        self.settings.exploring = not on

    def stats(self) -> dict[str, Any]:
        """Table sizes beside the paper's counts and, for COM, communications."""
        n = len(self.agents)
        entries = [agent.tables.entries() for agent in self.agents]
        stats: dict[str, Any] = {
            "learner": f"trash-hrl-{self.mode}",
            "learning_agents": n,
            "states_per_agent": N_VIEWS,
            "values_per_agent": value_counts(
                self.graph, n, communication=self.settings.communication != "free"
            )["total"],
            "paper_states_single_agent": PAPER_COUNTS["states_single_agent"],
            "table_entries": sum(entries),
            "table_entries_per_agent": entries,
            "primitive_steps": sum(agent.primitive_steps for agent in self.agents),
        }
        stats.update(communication_stats(self.agents, self.settings))
        return stats

    def _signature(self) -> dict[str, Any]:
        return {
            "learner": f"trash-hrl-{self.mode}",
            "tasks": [task.name for task in self.graph.subtasks],
            "agents": len(self.agents),
        }

    def save_policy(self, path: Path) -> None:
        """Write every agent's tables to ``path`` (numpy ``.npz``, no pickle)."""
        save_team_tables(path, self.agents, {**self._signature(), "config": self.config})

    def load_policy(self, path: Path) -> None:
        """Continue from the tables in ``path`` (applied when the run binds the world)."""
        self._loaded = read_policy(path)
        self._policy_path = path
        if self.agents:
            self._apply_policy(self._loaded)

    def _apply_policy(self, arrays: dict[str, np.ndarray]) -> None:
        load_team_tables(arrays, self.agents, self._signature(), self._policy_path)


def flat_options(world: TrashWorld) -> tuple[frozenset[int], ...]:
    """Per view, the behaviours that act there (navigation by location, pick at a can whose
    trash is there while the robot has room, put at the Dump while carrying)."""
    legal = legal_moves_by_location(world)
    can_class = tuple(world.location_class(*cell) for cell in world.layout.cans)
    dump_class = world.location_class(*world.layout.dump)
    options: list[frozenset[int]] = []
    for view in range(N_VIEWS):
        loc = view // 9
        acts = {int(a) for a in legal[loc]}
        statuses = [status_of(view, k) for k in range(N_CANS)]
        room = statuses.count(CARRIED) < world.capacity
        if room and any(loc // 4 == can_class[k] and statuses[k] == AT_CAN for k in range(N_CANS)):
            acts.add(int(Action.PICK))
        if loc // 4 == dump_class and CARRIED in statuses:
            acts.add(int(Action.PUT))
        options.append(frozenset(acts))
    return tuple(options)


class TrashFlatQ:
    """Flat Q-learning for one robot over its 1,116 views and the fourteen behaviours.

    The paper's flat baseline; the robot starts at the scenario's ``robots.single_start``.

    Args:
        alpha, epsilon, gamma: Q-learning's settings (schedules for the first two).
        legal_only: offer only behaviours that act in the view (``flat_options``).
    """

    testbed = "trash"  # the testbed it runs on; the plant refuses it by this

    single_robot = True

    def __init__(
        self, *, alpha: Any = 0.5, epsilon: Any = None, gamma: float = 1.0, legal_only: bool = True
    ) -> None:
        self.alpha = _schedule("alpha", alpha, 0.0, 1.0)
        self.epsilon = _schedule(
            "epsilon", DEFAULT_EPSILON if epsilon is None else epsilon, 0, None
        )
        self.gamma = _number("gamma", gamma, 0.0, 1.0)
        self.legal_only = _flag("legal_only", legal_only)
        self.config = {
            "alpha": alpha,
            "epsilon": DEFAULT_EPSILON if epsilon is None else epsilon,
            "gamma": gamma,
            "legal_only": legal_only,
        }
        self._evaluating = False
        self._loaded: dict[str, np.ndarray] | None = None

    @property
    def evaluating(self) -> bool:
        """Whether the learner acts (nearly) greedily and learns nothing."""
        return self._evaluating

    def bind(self, world: TrashWorld, rng: np.random.Generator) -> None:
        """One flat learner for the one robot."""
        table = flat_options(world)

        def available(state: tuple[int], action: int) -> bool:
            return action in table[state[0]]

        self.q = FlatQ(
            n_actions=len(Action),
            alpha=self.alpha,
            epsilon=self.epsilon,
            gamma=self.gamma,
            rng=rng.spawn(1)[0],
            available=available if self.legal_only else None,
        )
        self.set_evaluation(self._evaluating)
        if self._loaded is not None:
            self.q.load_arrays(self._loaded)

    def act(self, robot: int, view: int, reward: float, now: float) -> int:
        """Q-learning's step on the view."""
        return self.q.step((view,), reward, now)

    def finish(self, robot: int, view: int, reward: float, now: float, terminal: bool) -> None:
        """The episode is over."""
        self.q.finish(reward, now, terminal=terminal)

    def set_evaluation(self, on: bool) -> None:
        """Evaluation: act (nearly) greedily, learn nothing."""
        self._evaluating = on
        if hasattr(self, "q"):
            self.q.learning = self.q.exploring = not on

    def stats(self) -> dict[str, Any]:
        """Table size beside the paper's count."""
        return {
            "learner": "trash-flat-q",
            "learning_agents": 1,
            "states_per_agent": N_VIEWS,
            "values_per_agent": N_VIEWS * len(Action),
            "paper_states_single_agent": PAPER_COUNTS["states_single_agent"],
            "table_entries": self.q.entries(),
        }

    def save_policy(self, path: Path) -> None:
        """Write the Q table to ``path`` (numpy ``.npz``, no pickle)."""
        write_policy(path, self.q.to_arrays(), {"learner": "trash-flat-q", "config": self.config})

    def load_policy(self, path: Path) -> None:
        """Continue from the Q table in ``path``."""
        arrays = read_policy(path)
        meta = json.loads(str(arrays["__meta__"]))
        if meta.get("learner") != "trash-flat-q":
            raise PolicyError(f"{path}: policy is for {meta.get('learner')!r}, not trash-flat-q")
        self._loaded = arrays
