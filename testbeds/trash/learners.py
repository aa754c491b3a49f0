"""The trash collection task's learners: hierarchical (the paper's four) and flat Q.

``TrashHRL`` runs the Figure 1 task graph of ``testbeds.trash.graph`` in modes ``single``
(one robot does it all, from the middle of Room 1), ``selfish`` (two robots, each its own
hierarchy, blind to the other), ``coop`` (Cooperative HRL) and ``com-coop``
(COM-Cooperative HRL: the Figure 11 graph's communication level at Root, the core's
``Settings.communication``); ``TrashFlatQ``, one robot learning flat Q over the 1,116 views
and the fourteen behaviours. They are the controllers of the testbed (``testbeds.trash``):
``bind(world, rng)``, ``act``, ``finish``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from learners.flatq import FlatQ
from learners.maxq import (
    COMMUNICATION,
    HierarchicalAgent,
    Settings,
    Tables,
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
from testbeds.trash.graph import PAPER_COUNTS, build_graph, status_of, value_counts
from testbeds.trash.world import (
    AT_CAN,
    CARRIED,
    N_CANS,
    N_VIEWS,
    Action,
    TrashWorld,
    legal_moves_by_location,
)

MODES = ("single", "selfish", "coop", "com-coop")
"""The hierarchical trash learners: single-agent HRL (one robot), selfish HRL, Cooperative
HRL, COM-Cooperative HRL (the communication level of the Figure 11 graph at Root)."""

DEFAULT_EPSILON: dict[str, Any] = {"kind": "divide-by-self", "start": 0.2, "every": 5000.0}
"""Exploration: 0.2, then x <- x / (1 + x) every 5,000 steps (the paper's taxi rule; the
paper gives no settings for this task, docs/trash.md section 5)."""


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

    The controller protocol of the testbed (``testbeds.trash``): ``bind(world, rng)``, then
    ``act`` and ``finish`` (``testbeds.trash.world.TeamController``).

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
