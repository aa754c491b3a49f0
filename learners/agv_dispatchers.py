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
from pathlib import Path
from typing import Any

import numpy as np

import learners.config as config
from fms.actions import Primitive, n_primitive_actions
from fms.control import Level
from fms.plant import Plant
from learners.agv import AgvState, Observer, build_graph, legal_primitive
from learners.agv_config import (
    DEFAULT_EPSILON,
    MODES,
    PAPER_EPSILON,
    ROOT_EPSILON,
    FlatQConfig,
    HRLConfig,
)
from learners.agv_reward import MixReward
from learners.agv_zones import MakeWay
from learners.config import signature_of
from learners.flatq import FlatQ
from learners.maxq import ReferenceAgent
from learners.policy import (
    PolicyError,
    read_policy,
    write_policy,
)
from learners.team import TeamLearner

__all__ = [
    "DEFAULT_EPSILON",
    "MODES",
    "PAPER_EPSILON",
    "ROOT_EPSILON",
    "FlatQLearner",
    "HierarchicalLearner",
]

_IDLE = int(Primitive.IDLE)

PERIODIC_TOLERANCE = 0.01
"""How far values may still move when a periodic planning stops (``planning_every_s``)."""


def _make_way(plant: Plant) -> MakeWay | None:
    """Under zone control with several AGVs, what turns a blocking idle into a move."""
    return MakeWay(plant) if plant.zone_control and plant.n_agvs > 1 else None


class HierarchicalLearner(TeamLearner):
    """MAXQ-style hierarchical learning agents on the AGV task graph.

    Built from the keyword settings of ``learners.agv_config.HRLConfig`` (its fields, their
    defaults and what each does).
    """

    level = Level.PRIMITIVE

    __signature__ = signature_of(HRLConfig)  # the settings a user may give: HRLConfig's

    table_settings = (
        "joint",
        "root_abstraction",
        "task_abstraction",
        "gamma",
        "discount",
        "mix_window_s",
    )  # what the tables key on or sum; a policy of another reward is refused on apply

    def __init__(self, **settings: Any) -> None:
        options = HRLConfig(**settings)
        self.options = options
        self.mode = options.mode
        self.reward = options.reward
        self.mix_window_s = float(options.mix_window_s)
        self.settings = options.learning_settings()
        self.config = options.recorded()
        self.root_abstraction = options.root_abstraction
        self.task_abstraction = options.task_abstraction
        self.share_navigation = options.share_navigation
        self.joint = options.joint
        self.legal_only = options.legal_only
        self.plant: Plant | None = None
        self.agents: list[ReferenceAgent] = []  # HierarchicalAgent; ReferenceAgent in tests
        self._planning_sweeps: list[int] | None = None
        self.planning_every_s = float(options.planning_every_s)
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
        self.make_agents(learners, rng)
        self._planning_sweeps = None
        periodic = self.options.planning == "periodic"
        self._next_planning = self.planning_every_s if periodic else math.inf
        self._periodic_sweeps = 0
        self._previous_status = [0] * plant.n_agvs
        self._observe = Observer(plant)
        self._make_way = _make_way(plant)
        self._mix_reward = MixReward(plant, self.mix_window_s) if self.reward == "mix" else None
        # The fleet this learner works with: the run's ceiling is that fleet's.
        self.working_agvs = learners
        if self._loaded is not None:
            self.apply_policy(self._loaded)

    def decide(self, agv: int) -> int:
        """The next primitive of ``agv``, after learning from its last one."""
        plant = self.plant
        assert plant is not None, "bind() first"
        if agv >= len(self.agents):
            # A parked AGV, which makes way under zone control.
            return _IDLE if self._make_way is None else self._make_way(agv, _IDLE)
        status = plant.agv_load[agv]
        previous = self._previous_status[agv]
        self._previous_status[agv] = status
        state, reward = self.observe(agv, status, previous)
        now = plant.env.now
        if now >= self._next_planning:
            self._plan_now(now)
        action = self.agents[agv].step(state, reward, now)
        if action == _IDLE and self._make_way is not None:
            return self._make_way(agv, action)  # make way rather than idle where one waits
        return action

    def observe(self, agv: int, status: int, previous: int) -> tuple[AgvState, float]:
        """What ``agv``'s agent sees now and what its last primitive earned: its state
        (``learners.agv.Observer``'s, built here, as this runs at every primitive) and its
        reward. ``status`` is its load now, ``previous`` its load at its last decision."""
        plant = self.plant
        assert plant is not None, "bind() first"
        event = previous if previous and not status else 0
        observe = self._observe
        if plant.levels_version != observe.version:
            observe.refresh()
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
        return state, reward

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

    def end_training(self) -> None:
        """The training run is over: unless ``planning = "none"``, consolidate every agent's
        tables once (``learners.maxq.HierarchicalAgent.consolidate``). ``save_policy``
        calls it; calling it again, or in evaluation, does nothing."""
        if (
            not self.settings.planning
            or not self.settings.learning
            or self._planning_sweeps is not None
        ):
            return
        self._planning_sweeps = [agent.consolidate() for agent in self.agents]

    @property
    def learner_name(self) -> str:
        """``hrl-<mode>``."""
        return f"hrl-{self.mode}"

    def stats(self) -> dict[str, Any]:
        """Table sizes, for ``summary.json``."""
        stats = self.team_stats()
        stats["table_bytes"] = sum(agent.tables.nbytes() for agent in self.agents)
        stats["primitive_steps"] = self.primitive_steps()
        stats.update(self.communication_stats())
        if self._planning_sweeps is not None:
            stats["planning_sweeps"] = list(self._planning_sweeps)
        if self._periodic_sweeps:
            stats["periodic_planning_sweeps"] = self._periodic_sweeps
        return stats

    def save_policy(self, path: Path) -> None:
        """Write every agent's tables to ``path`` (numpy ``.npz``, no pickle), after
        ``end_training``."""
        self.end_training()
        super().save_policy(path)

    def apply_policy(self, arrays: dict[str, np.ndarray]) -> None:
        """Load ``arrays`` into the bound agents, refusing a policy of the other reward."""
        # Root's tables under the mix reward key on the lagging type as well: they read
        # nothing meaningful under the other reward.
        saved = json.loads(str(arrays["__meta__"])).get("config", {}).get("reward", "paper")
        if saved != self.reward:
            raise PolicyError(
                f"{self._policy_path}: policy was trained with reward={saved!r}, this run has "
                f"reward={self.reward!r} (set --set 'reward=\"{saved}\"')"
            )
        super().apply_policy(arrays)


class FlatQLearner:
    """Single-agent flat Q-learning over the full AGV state and the primitive actions.

    The state is the whole tuple of ``learners.agv.observe`` (location, heading, load status,
    every buffer, the warehouse); AGV 0 learns, the others are parked. ``legal_only`` offers
    the same primitives the hierarchical learners may choose from, so that the comparison is
    about the hierarchy alone.
    """

    level = Level.PRIMITIVE

    __signature__ = signature_of(FlatQConfig)  # the settings a user may give: FlatQConfig's

    def __init__(self, **settings: Any) -> None:
        options = FlatQConfig(**settings)
        self.alpha, self.epsilon, self.gamma = config.flat_q_schedules(options)
        self.legal_only = options.legal_only
        self.config = options.recorded()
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
