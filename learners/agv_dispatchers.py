"""The paper's learners as dispatchers: single-agent, selfish and Cooperative HRL, flat Q.

Each is a primitive-level ``fms.plant.Controller``: at every decision point of an AGV it
observes the AGV's state, learns from the reward of its last primitive (the plant's
``last_reward``), and answers with the next primitive. Learning is online during the run.
Single-agent learners drive AGV 0 and keep the others parked (idle at their start), so the
plant's fleet stays that of the scenario. Under zone control an AGV that would idle on a node
another AGV waits to enter makes way instead (``learners.agv_zones``), parked ones included.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fms.actions import Primitive, n_primitive_actions
from fms.control import Level
from fms.plant import Plant
from learners.agv import (
    JOINT_CONTEXTS,
    ROOT_ABSTRACTIONS,
    TASK_ABSTRACTIONS,
    AgvState,
    Observer,
    build_graph,
    legal_primitive,
)
from learners.agv_reward import REWARDS, MixReward
from learners.agv_zones import MakeWay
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

PAPER_EPSILON: dict[str, Any] = {
    "kind": "paper",
    "start": 0.3,
    "hold": 2000.0,
    "every": 60.0,
    "divisor": 1.01,
}
"""The paper's exploration as the project's design notes give it: 0.3, held (here for
2,000 s), then divided by 1.01 every 60 s (below 0.01 after about 22,500 s)."""

ROOT_EPSILON: dict[str, Any] = {**PAPER_EPSILON, "divisor": 1.003}
"""Root's exploration: as ``PAPER_EPSILON`` but divided by 1.003 every 60 s (below 0.01 after
about 70,000 s). Which station an AGV serves is learned at Root, and once exploration stops
an AGV keeps the station cycle it has; navigation needs no such time (every move teaches all
ten destinations, ``share_navigation``, and planning makes the tables consistent), and a
random move there costs a lap of the one-way loop. docs/model.md section 9.6 has the
measurements that chose it."""

DEFAULT_EPSILON: dict[str, Any] = {"Root": ROOT_EPSILON, "*": PAPER_EPSILON}
"""The hierarchical learners' default exploration: ``ROOT_EPSILON`` at Root,
``PAPER_EPSILON`` at every other subtask."""

MODES = ("single", "selfish", "coop", "coop-nav", "com-coop")
"""The hierarchical learners' modes."""

_IDLE = int(Primitive.IDLE)

PERIODIC_TOLERANCE = 0.01
"""How far values may still move when a periodic planning stops (``planning_every_s``)."""


def _epsilon_setting(spec: Any) -> Schedule | dict[str, Schedule]:
    if isinstance(spec, Mapping) and "kind" not in spec:
        if "*" not in spec:
            raise ValueError(
                "epsilon: a table per subtask needs a '*' entry for the other subtasks "
                f"(got {sorted(spec)})"
            )
        schedules = {str(name): make_schedule(value) for name, value in spec.items()}
        for name, schedule in schedules.items():
            _check_range(f"epsilon.{name}", schedule, 0.0, None)
        return schedules
    schedule = make_schedule(spec)
    _check_range("epsilon", schedule, 0.0, None)
    return schedule


def _check_range(name: str, schedule: Schedule, low: float, high: float | None) -> None:
    """A schedule's starting value must lie in [low, high]."""
    start = schedule.value(0.0)
    if not (start >= low and (high is None or start <= high)):
        bounds = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise ValueError(f"{name} must be {bounds} (got {start})")


def _number(name: str, value: Any, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number in [{low}, {high}] (got {value!r})")
    if not low <= value <= high:
        raise ValueError(f"{name} must be in [{low}, {high}] (got {value})")
    return float(value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false (got {value!r})")
    return value


def _alpha_setting(spec: Any) -> Schedule:
    schedule = make_schedule(spec)
    _check_range("alpha", schedule, 0.0, 1.0)
    return schedule


def _make_way(plant: Plant) -> MakeWay | None:
    """Under zone control with several AGVs, what turns a blocking idle into a move."""
    return MakeWay(plant) if plant.zone_control and plant.n_agvs > 1 else None


class HierarchicalLearner:
    """MAXQ-style hierarchical learning agents on the AGV task graph.

    Args:
        mode: ``"single"`` (one AGV learns alone), ``"selfish"`` (every AGV learns its own
            hierarchy, ignoring the others), ``"coop"`` (Cooperative HRL: Root cooperative),
            ``"coop-nav"`` (Root and the navigation subtasks cooperative), ``"com-coop"``
            (COM-Cooperative HRL: Root cooperative behind the MAXQ core's communication
            level, ``learners.maxq.Settings.communication``).
        alpha: learning rate, a number or a schedule table.
        epsilon: exploration, a number, a schedule table (``{"kind": "paper", ...}``), or a
            table of those per subtask name (``"*"`` for the others).
        gamma: discount factor.
        discount: ``"step"`` (per primitive step, the paper) or ``"time"`` (per second).
        exploration: ``"epsilon-greedy"`` or ``"softmax"``.
        joint: how cooperative subtasks key joint values: ``"same-task"`` (how many other
            AGVs run the subtask being valued) or ``"full"`` (the ordered tuple of what
            every other AGV runs); see ``learners.agv.build_graph``.
        legal_only: offer primitives only where they can act (``learners.agv.build_graph``).
        first_update: ``"target"`` (default) or ``"blend"`` (the paper's update)
            (``learners.maxq.Settings``).
        evaluation_epsilon: the exploration left in evaluation (``learners.maxq.Settings``).
        frozen_unseen: ``"mean"``, ``"worst"`` or ``"zero"``: how a frozen agent reads a
            value it never updated (``learners.maxq.Settings``).
        share_navigation: all-goals updating of the navigation subtasks
            (``learners.agv.build_graph``).
        root_abstraction: ``"paper"``, ``"located"`` or ``"buffers"``
            (``learners.agv.build_graph``).
        task_abstraction: ``"located"`` or ``"end-state"``: what DMi and DAi key their
            completion values on (``learners.agv.build_graph``).
        planning: ``"end"`` (default): when a training run ends, plan on the transitions
            seen below the root until the tables agree with themselves
            (``end_training``, ``learners.maxq.HierarchicalAgent.consolidate``); ``"none"``
            saves the tables as online learning left them.
        planning_every_s: with ``planning = "end"``, also plan every this many simulated
            seconds while learning (to the looser ``PERIODIC_TOLERANCE``); 0 plans only
            at the end. Ignored with ``planning = "none"``.
        frozen_self_loops: a frozen agent values repeating a primitive that changed nothing
            as what it is (``learners.maxq.Settings.frozen_self_loops``).
        frozen_joint_backoff: a frozen agent reads a joint value it never updated as the
            mean of that state's values under the teammate contexts it saw
            (``learners.maxq.Settings.frozen_joint_backoff``).
        comm_cost: com-coop only: the price of a communication, >= 0
            (``learners.maxq.Settings.comm_cost``).
        communicate: com-coop only: ``"learned"``, ``"always"`` or ``"never"``.
        reward: ``"paper"`` (default): the plant's reward, +20 per successful load or
            unload whatever the type; ``"mix"``: each success weighted by how far its part
            type lags the demanded mix (``learners.agv_reward``, docs/model.md section 9.6).
        mix_window_s: with ``reward = "mix"``, the span in seconds over which the served
            mix is counted (0: the whole run; ``learners.agv_reward.MixReward``).
    """

    level = Level.PRIMITIVE

    def __init__(
        self,
        *,
        mode: str = "coop",
        alpha: Any = 0.2,
        epsilon: Any = None,
        gamma: float = 0.99,
        discount: str = "step",
        exploration: str = "epsilon-greedy",
        joint: str = "same-task",
        legal_only: bool = True,
        first_update: str = "target",
        evaluation_epsilon: float = 0.0,
        frozen_unseen: str = "mean",
        share_navigation: bool = True,
        root_abstraction: str = "paper",
        task_abstraction: str = "located",
        planning: str = "end",
        planning_every_s: float = 10000.0,
        frozen_self_loops: bool = True,
        frozen_joint_backoff: bool = True,
        comm_cost: float = 0.0,
        communicate: str = "learned",
        reward: str = "paper",
        mix_window_s: float = 0.0,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)} (got {mode!r})")
        if mode != "com-coop" and (comm_cost != 0 or communicate != "learned"):
            raise ValueError(
                f"comm_cost and communicate are settings of com-coop-hrl, not {mode}-hrl"
            )
        if communicate not in COMMUNICATION[1:]:
            raise ValueError(
                f"communicate must be one of {', '.join(COMMUNICATION[1:])} (got {communicate!r})"
            )
        if joint not in JOINT_CONTEXTS:
            raise ValueError(f"joint must be one of {', '.join(JOINT_CONTEXTS)} (got {joint!r})")
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)} (got {reward!r})")
        self.reward = reward
        self.mix_window_s = _number("mix_window_s", mix_window_s, 0.0, math.inf)
        if reward != "mix" and mix_window_s != 0.0:
            raise ValueError('mix_window_s is a setting of reward = "mix"')
        _flag("legal_only", legal_only)
        self.mode = mode
        self.settings = Settings(
            alpha=_alpha_setting(alpha),
            epsilon=_epsilon_setting(DEFAULT_EPSILON if epsilon is None else epsilon),
            gamma=_number("gamma", gamma, 0.0, 1.0),
            discount=discount,
            exploration=exploration,
            first_update=first_update,
            evaluation_epsilon=_number("evaluation_epsilon", evaluation_epsilon, 0.0, 1.0),
            communication=communicate if mode == "com-coop" else "free",
            comm_cost=_number("comm_cost", comm_cost, 0.0, math.inf),
            frozen_unseen=frozen_unseen,
            planning=planning,
            frozen_self_loops=_flag("frozen_self_loops", frozen_self_loops),
            frozen_joint_backoff=_flag("frozen_joint_backoff", frozen_joint_backoff),
        )
        self.config = {
            "mode": mode,
            "alpha": alpha,
            "epsilon": DEFAULT_EPSILON if epsilon is None else epsilon,
            "gamma": gamma,
            "discount": discount,
            "exploration": exploration,
            "joint": joint,
            "legal_only": legal_only,
            "first_update": first_update,
            "evaluation_epsilon": evaluation_epsilon,
            "frozen_unseen": frozen_unseen,
            "share_navigation": share_navigation,
            "root_abstraction": root_abstraction,
            "task_abstraction": task_abstraction,
            "planning": planning,
            "planning_every_s": planning_every_s,
            "frozen_self_loops": frozen_self_loops,
            "frozen_joint_backoff": frozen_joint_backoff,
        }
        if reward != "paper":  # recorded when set, so the paper's policies read as before
            self.config.update(reward=reward, mix_window_s=mix_window_s)
        if mode == "com-coop":
            self.config.update(comm_cost=comm_cost, communicate=communicate)
        if root_abstraction not in ROOT_ABSTRACTIONS:
            raise ValueError(
                f"root_abstraction must be one of {', '.join(ROOT_ABSTRACTIONS)} "
                f"(got {root_abstraction!r})"
            )
        self.root_abstraction = root_abstraction
        if task_abstraction not in TASK_ABSTRACTIONS:
            raise ValueError(
                f"task_abstraction must be one of {', '.join(TASK_ABSTRACTIONS)} "
                f"(got {task_abstraction!r})"
            )
        self.task_abstraction = task_abstraction
        self.share_navigation = _flag("share_navigation", share_navigation)
        self.joint = joint
        self.legal_only = legal_only
        self.plant: Plant | None = None
        self.agents: list[HierarchicalAgent] = []
        self._loaded: dict[str, np.ndarray] | None = None
        self._planning_sweeps: list[int] | None = None
        self.planning_every_s = _number("planning_every_s", planning_every_s, 0.0, math.inf)
        self._next_planning = math.inf
        self._periodic_sweeps = 0

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Build the graph for ``plant`` and one learning agent per AGV it drives."""
        self.plant = plant
        agv_graph = build_graph(
            plant,
            cooperative_root=self.mode in ("coop", "coop-nav", "com-coop"),
            cooperative_nav=self.mode == "coop-nav",
            joint=self.joint,
            legal_only=self.legal_only,
            share_navigation=self.share_navigation,
            root_abstraction=self.root_abstraction,
            task_abstraction=self.task_abstraction,
            lag_at_root=self.reward == "mix",
        )
        self.graph = agv_graph.graph
        learners = 1 if self.mode == "single" else plant.n_agvs
        team = Team(self.graph, learners) if self.graph.joint_values else None
        streams = rng.spawn(learners)
        self.agents = [
            HierarchicalAgent(
                self.graph, Tables(self.graph), self.settings, streams[k], team=team, index=k
            )
            for k in range(learners)
        ]
        self._planning_sweeps = None
        periodic = self.settings.planning != "none" and self.planning_every_s > 0
        self._next_planning = self.planning_every_s if periodic else math.inf
        self._periodic_sweeps = 0
        self._previous_status = [0] * plant.n_agvs
        self._observe = Observer(plant)
        self._make_way = _make_way(plant)
        self._mix_reward = MixReward(plant, self.mix_window_s) if self.reward == "mix" else None
        # The fleet this learner works with: the run's ceiling is that fleet's.
        self.working_agvs = learners
        if self._loaded is not None:
            self._apply_policy(self._loaded)

    def decide(self, agv: int) -> int:
        """The next primitive of ``agv``, after learning from its last one."""
        plant = self.plant
        assert plant is not None, "bind() first"
        if agv >= len(self.agents):
            # A parked AGV, which makes way under zone control.
            return _IDLE if self._make_way is None else self._make_way(agv, _IDLE)
        status = plant.agv_load[agv]
        previous = self._previous_status[agv]
        event = previous if previous and not status else 0
        self._previous_status[agv] = status
        observe = self._observe
        if plant.levels_version != observe.version:
            observe.refresh()
        # learners.agv.Observer's state, built here: this runs at every primitive.
        state: AgvState = (
            plant.agv_location[agv],
            plant.agv_heading[agv],
            status,
            *observe.levels,
            event,
        )
        reward = plant.last_reward[agv]
        mix = self._mix_reward
        if mix is not None:
            reward = mix(reward, previous, status)
            state = (*state, mix.lagging())  # Root sees what the reward depends on
        now = plant.env.now
        if now >= self._next_planning:
            self._plan_now(now)
        action = self.agents[agv].step(state, reward, now)
        if action == _IDLE and self._make_way is not None:
            return self._make_way(agv, action)  # make way rather than idle where one waits
        return action

    def _plan_now(self, now: float) -> None:
        """Periodic planning while learning: a few sweeps to a looser tolerance, since the
        tables move on anyway; the end of training plans to the fixed point."""
        while self._next_planning <= now:
            self._next_planning += self.planning_every_s
        if not self.settings.learning:
            return
        for agent in self.agents:
            self._periodic_sweeps += agent.consolidate(tolerance=PERIODIC_TOLERANCE)

    # --------------------------------------------------------------- runner hooks

    def set_evaluation(self, on: bool) -> None:
        """Evaluation: act greedily, learn nothing."""
        self.settings.learning = not on
        self.settings.exploring = not on

    def end_training(self) -> None:
        """The training run is over: with ``planning = "end"``, consolidate every agent's
        tables once (``learners.maxq.HierarchicalAgent.consolidate``). ``save_policy``
        calls it; calling it again, or in evaluation, does nothing."""
        if (
            self.settings.planning == "none"
            or not self.settings.learning
            or self._planning_sweeps is not None
        ):
            return
        self._planning_sweeps = [agent.consolidate() for agent in self.agents]

    def stats(self) -> dict[str, Any]:
        """Table sizes, for ``summary.json``."""
        entries = [agent.tables.entries() for agent in self.agents]
        stats: dict[str, Any] = {
            "learner": f"hrl-{self.mode}",
            "learning_agents": len(self.agents),
            "table_entries": sum(entries),
            "table_entries_per_agent": entries,
            "table_bytes": sum(agent.tables.nbytes() for agent in self.agents),
            "primitive_steps": sum(agent.primitive_steps for agent in self.agents),
        }
        stats.update(communication_stats(self.agents, self.settings))
        if self._planning_sweeps is not None:
            stats["planning_sweeps"] = list(self._planning_sweeps)
        if self._periodic_sweeps:
            stats["periodic_planning_sweeps"] = self._periodic_sweeps
        return stats

    def _signature(self) -> dict[str, Any]:
        return {
            "learner": f"hrl-{self.mode}",
            "tasks": [task.name for task in self.graph.subtasks],
            "agents": len(self.agents),
        }

    def save_policy(self, path: Path) -> None:
        """Write every agent's tables to ``path`` (numpy ``.npz``, no pickle), after
        ``end_training``."""
        self.end_training()
        save_team_tables(path, self.agents, {**self._signature(), "config": self.config})

    def load_policy(self, path: Path) -> None:
        """Continue from the tables in ``path`` (applied when the run binds the plant)."""
        self._loaded = read_policy(path)
        self._policy_path = path
        if self.plant is not None:
            self._apply_policy(self._loaded)

    def _apply_policy(self, arrays: dict[str, np.ndarray]) -> None:
        # Root's tables under the mix reward key on the lagging type as well: they read
        # nothing meaningful under the other reward.
        saved = json.loads(str(arrays["__meta__"])).get("config", {}).get("reward", "paper")
        if saved != self.reward:
            raise PolicyError(
                f"{self._policy_path}: policy was trained with reward={saved!r}, this run has "
                f"reward={self.reward!r} (set --set 'reward=\"{saved}\"')"
            )
        load_team_tables(arrays, self.agents, self._signature(), self._policy_path)


class FlatQLearner:
    """Single-agent flat Q-learning over the full AGV state and the primitive actions.

    The state is the whole tuple of ``learners.agv.observe`` (location, heading, load status,
    every buffer, the warehouse); AGV 0 learns, the others are parked. ``legal_only`` offers
    the same primitives the hierarchical learners may choose from, so that the comparison is
    about the hierarchy alone.
    """

    level = Level.PRIMITIVE

    def __init__(
        self,
        *,
        alpha: Any = 0.2,
        epsilon: Any = None,
        gamma: float = 0.99,
        legal_only: bool = True,
    ) -> None:
        self.alpha = _alpha_setting(alpha)
        epsilon_schedule = make_schedule(PAPER_EPSILON if epsilon is None else epsilon)
        _check_range("epsilon", epsilon_schedule, 0.0, None)
        self.epsilon = epsilon_schedule
        self.gamma = _number("gamma", gamma, 0.0, 1.0)
        self.legal_only = _flag("legal_only", legal_only)
        self.config = {
            "alpha": alpha,
            "epsilon": PAPER_EPSILON if epsilon is None else epsilon,
            "gamma": gamma,
            "legal_only": legal_only,
        }
        self.plant: Plant | None = None
        self.learning = True
        self.exploring = True
        self._loaded: dict[str, np.ndarray] | None = None

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """One flat learner for AGV 0."""
        self.plant = plant
        self.q = FlatQ(
            n_actions=n_primitive_actions(plant.n_types),
            alpha=self.alpha,
            epsilon=self.epsilon,
            gamma=self.gamma,
            rng=rng.spawn(1)[0],
            available=legal_primitive(plant) if self.legal_only else None,
        )
        self._observe = Observer(plant)
        self._make_way = _make_way(plant)
        self.working_agvs = 1  # the others are parked: the run's ceiling is one AGV's
        self.q.learning = self.learning
        self.q.exploring = self.exploring
        if self._loaded is not None:
            self.q.load_arrays(self._loaded)

    def decide(self, agv: int) -> int:
        """AGV 0 learns and acts; the others idle."""
        plant = self.plant
        assert plant is not None, "bind() first"
        if agv:
            # A parked AGV, which makes way under zone control.
            return _IDLE if self._make_way is None else self._make_way(agv, _IDLE)
        state = self._observe(0, 0)
        action = self.q.step(state, plant.last_reward[0], plant.env.now)
        if action == _IDLE and self._make_way is not None:
            return self._make_way(0, action)
        return action

    def set_evaluation(self, on: bool) -> None:
        """Evaluation: act greedily, learn nothing."""
        self.learning = self.exploring = not on

    def stats(self) -> dict[str, Any]:
        """Table size, for ``summary.json``."""
        return {
            "learner": "flat-q",
            "learning_agents": 1,
            "table_entries": self.q.entries(),
            "table_bytes": self.q.nbytes(),
        }

    def save_policy(self, path: Path) -> None:
        """Write the Q table to ``path`` (numpy ``.npz``, no pickle)."""
        write_policy(path, self.q.to_arrays(), {"learner": "flat-q", "config": self.config})

    def load_policy(self, path: Path) -> None:
        """Continue from the Q table in ``path``."""
        arrays = read_policy(path)
        meta = json.loads(str(arrays["__meta__"]))
        if meta.get("learner") != "flat-q":
            raise PolicyError(f"{path}: policy is for {meta.get('learner')!r}, not flat-q")
        self._loaded = arrays
