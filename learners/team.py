"""What every domain's hierarchical team learner shares: its evaluation switch, its table
counts and its policy file.

A domain's learner (the plant's ``learners.agv_dispatchers.HierarchicalLearner``, the
taxi's and the trash task's in their testbeds) builds its task graph and one
``learners.maxq.HierarchicalAgent`` per agent when it binds its simulator, and drives them;
``TeamLearner`` holds the rest, written once: switching to evaluation, the counts a run's
summary reports, and saving and loading the agents' tables with the metadata that refuses
a policy of another learner, task graph or team size.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from learners.maxq import (
    HierarchicalAgent,
    Settings,
    Tables,
    TaskGraph,
    Team,
    communication_stats,
)
from learners.policy import load_team_tables, read_policy, save_team_tables


class TeamLearner:
    """The shared part of a hierarchical team learner.

    A subclass sets ``settings`` and ``config`` in its constructor and ``graph`` and
    ``agents`` when it binds, and names itself with ``learner_name``.
    """

    agent_class: type[HierarchicalAgent] = HierarchicalAgent
    """The agent ``make_agents`` builds (a test may build the core's ``ReferenceAgent``)."""
    settings: Settings
    """The MAXQ core's settings, shared by every agent of the team."""
    config: dict[str, Any]
    """The settings a saved policy records (the learner's config dataclass, ``recorded``)."""
    graph: TaskGraph
    agents: list[HierarchicalAgent]
    _loaded: dict[str, np.ndarray] | None = None
    _policy_path: Path | None = None

    @property
    def learner_name(self) -> str:
        """The learner's name in policy files and summaries (``hrl-coop``, ...)."""
        raise NotImplementedError

    def make_agents(self, learners: int, rng: np.random.Generator) -> None:
        """One agent per learner on ``graph``, each with its own tables and its own stream
        spawned from ``rng``, in one team where the graph keys joint values."""
        graph = self.graph
        team = Team(graph, learners) if graph.joint_values else None
        streams = rng.spawn(learners)
        self.agents = [
            self.agent_class(graph, Tables(graph), self.settings, streams[k], team=team, index=k)
            for k in range(learners)
        ]

    def set_evaluation(self, on: bool) -> None:
        """Evaluation: act (nearly) greedily, learn nothing."""
        self.settings.learning = not on
        self.settings.exploring = not on

    def team_stats(self) -> dict[str, Any]:
        """The learner, its agents and their table entries, for ``summary.json``."""
        entries = [agent.tables.entries() for agent in self.agents]
        return {
            "learner": self.learner_name,
            "learning_agents": len(self.agents),
            "table_entries": sum(entries),
            "table_entries_per_agent": entries,
        }

    def communication_stats(self) -> dict[str, Any]:
        """What the team communicated (COM-Cooperative HRL; empty otherwise)."""
        return communication_stats(self.agents, self.settings)

    def primitive_steps(self) -> int:
        """The primitive actions the team's agents took."""
        return sum(agent.primitive_steps for agent in self.agents)

    def policy_signature(self) -> dict[str, Any]:
        """What a policy file must match to be loaded: learner, subtasks, team size."""
        return {
            "learner": self.learner_name,
            "tasks": [task.name for task in self.graph.subtasks],
            "agents": len(self.agents),
        }

    def save_policy(self, path: Path) -> None:
        """Write every agent's tables to ``path`` (numpy ``.npz``, no pickle)."""
        save_team_tables(path, self.agents, {**self.policy_signature(), "config": self.config})

    def load_policy(self, path: Path) -> None:
        """Continue from the tables in ``path`` (applied when the learner binds, or now if it
        is bound)."""
        self._loaded = read_policy(path)
        self._policy_path = path
        if self.agents:
            self.apply_policy(self._loaded)

    def apply_policy(self, arrays: dict[str, np.ndarray]) -> None:
        """Load ``arrays`` (a read policy) into the bound agents, refusing a mismatch."""
        load_team_tables(arrays, self.agents, self.policy_signature(), self._policy_path)
