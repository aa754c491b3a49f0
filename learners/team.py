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

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from learners.maxq import (
    HierarchicalAgent,
    ReferenceAgent,
    Settings,
    Tables,
    TaskGraph,
    Team,
    communication_stats,
)
from learners.policy import (
    PolicyError,
    load_team_tables,
    policy_meta,
    read_policy,
    save_team_tables,
)


class TeamLearner:
    """The shared part of a hierarchical team learner.

    A subclass sets ``settings`` and ``config`` in its constructor and ``graph`` and
    ``agents`` when it binds, and names itself with ``learner_name``.
    """

    agent_class: type[ReferenceAgent] = HierarchicalAgent
    """The agent ``make_agents`` builds (a test may build the core's ``ReferenceAgent``)."""
    settings: Settings
    """The MAXQ core's settings, shared by every agent of the team."""
    config: dict[str, Any]
    """The settings a saved policy records (the learner's config dataclass, ``recorded``)."""
    graph: TaskGraph
    agents: list[ReferenceAgent]
    options: Any
    """The learner's config dataclass (its settings as given)."""
    table_settings: tuple[str, ...] = ()
    """The settings that change what a saved table means (its keys, or what its values sum):
    a policy saved under other values of these is refused, whatever else may differ."""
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
        is bound), refusing one saved under other ``table_settings``."""
        arrays = read_policy(path)
        self._check_table_settings(policy_meta(arrays, path), path)
        self._loaded = arrays
        self._policy_path = path
        if self.agents:
            self.apply_policy(self._loaded)

    def _check_table_settings(self, meta: dict[str, Any], path: Path) -> None:
        saved = meta.get("config")
        if not isinstance(saved, dict):
            return  # a policy without its settings: the tables' shapes are checked on apply
        defaults = {f.name: f.default for f in dataclasses.fields(self.options)}
        for key in self.table_settings:
            trained = saved.get(key, defaults.get(key))
            now = getattr(self.options, key)
            if trained != now:
                raise PolicyError(
                    f"{path}: policy saved with {key}={trained!r}, this run has {key}={now!r}; "
                    f"its tables mean something else under {key}={now!r} (evaluate with the "
                    f"setting it was trained with: --set '{key}={_toml(trained)}')"
                )

    def apply_policy(self, arrays: dict[str, np.ndarray]) -> None:
        """Load ``arrays`` (a read policy) into the bound agents, refusing a mismatch."""
        load_team_tables(arrays, self.agents, self.policy_signature(), self._policy_path)


def _toml(value: Any) -> str:
    """``value`` as a TOML value for ``--set`` (strings quoted, booleans lower case)."""
    return json.dumps(value)
