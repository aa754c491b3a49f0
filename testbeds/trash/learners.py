"""The trash collection task's learners: hierarchical (the paper's four) and flat Q.

``TrashHRL`` runs the Figure 1 task graph of ``testbeds.trash.graph`` in modes ``single``
(one robot does it all, from the middle of Room 1), ``selfish`` (two robots, each its own
hierarchy, blind to the other), ``coop`` (Cooperative HRL) and ``com-coop``
(COM-Cooperative HRL: the Figure 11 graph's communication level at Root, the core's
``Settings.communicate``); ``TrashFlatQ``, one robot learning flat Q over the 1,116 views
and the fourteen behaviours. They are the controllers of the testbed (``testbeds.trash``):
``bind(world, rng)``, ``act``, ``finish``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

import learners.config as config
from learners.config import signature_of
from learners.flatq import FlatQ
from learners.maxq import ReferenceAgent
from learners.policy import PolicyError, read_policy, write_policy
from learners.team import TeamLearner
from testbeds.trash.config import TrashFlatQConfig, TrashHRLConfig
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


class TrashHRL(TeamLearner):
    """Hierarchical learners on the trash task, one agent per robot, each with its own tables.

    The controller protocol of the testbed (``testbeds.trash``): ``bind(world, rng)``, then
    ``act`` and ``finish`` (``testbeds.trash.episodes.TeamController``).

    Built from the keyword settings of ``testbeds.trash.config.TrashHRLConfig``.
    """

    testbed = "trash"  # the testbed it runs on; the plant refuses it by this

    __signature__ = signature_of(TrashHRLConfig)  # the settings a user may give
    table_settings = ("gamma",)  # what the values sum

    def __init__(self, **settings: Any) -> None:
        options = TrashHRLConfig(**settings)
        self.options = options
        self.mode = options.mode
        self.single_robot = options.mode == "single"
        self.legal_only = options.legal_only
        self.share_navigation = options.share_navigation
        self.settings = options.learning_settings()
        self.config = options.recorded()
        self.agents: list[ReferenceAgent] = []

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
        self.make_agents(world.n_robots, rng)
        self._steps = [agent.step for agent in self.agents]
        if self._loaded is not None:
            self.apply_policy(self._loaded)

    def act(self, robot: int, view: int, reward: float, now: float) -> int:
        """The robot's agent learns from its last behaviour and chooses the next."""
        return self._steps[robot](view, reward, now)

    def finish(self, robot: int, view: int, reward: float, now: float, terminal: bool) -> None:
        """The robot's episode is over (its task done, or cut)."""
        self.agents[robot].finish(view, reward, now, terminal)

    # --------------------------------------------------------------- runner hooks

    @property
    def learner_name(self) -> str:
        """``trash-hrl-<mode>``."""
        return f"trash-hrl-{self.mode}"

    def stats(self) -> dict[str, Any]:
        """Table sizes beside the paper's counts and, for COM, communications."""
        stats = self.team_stats()
        stats["states_per_agent"] = N_VIEWS
        stats["values_per_agent"] = value_counts(
            self.graph, len(self.agents), communication=self.settings.communicate != "free"
        )["total"]
        stats["paper_states_single_agent"] = PAPER_COUNTS["states_single_agent"]
        stats["primitive_steps"] = self.primitive_steps()
        stats.update(self.communication_stats())
        return stats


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

    __signature__ = signature_of(TrashFlatQConfig)  # the settings a user may give

    def __init__(self, **settings: Any) -> None:
        options = TrashFlatQConfig(**settings)
        self.alpha, self.epsilon, self.gamma = config.flat_q_schedules(options)
        self.legal_only = options.legal_only
        self.config = options.recorded()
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
