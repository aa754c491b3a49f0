"""The settings of the plant's learners, stated once: ``HRLConfig`` and ``FlatQConfig``.

A scenario file's ``[coop-hrl]`` table, a config file and ``--set key=value`` name these
fields; ``learners.agv_dispatchers`` builds its learners from them. Each field's docstring
says what it does; docs/model.md section 9 says why each default is what it is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import learners.config as config
from learners.agv import JOINT_CONTEXTS, ROOT_ABSTRACTIONS, TASK_ABSTRACTIONS
from learners.agv_reward import REWARDS
from learners.maxq import Settings
from learners.schedules import Schedule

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

PLANNING = ("none", "end", "periodic")
"""When the hierarchical learners plan on their recorded model (``HRLConfig.planning``)."""


def epsilon_schedules(spec: Any) -> Schedule | dict[str, Schedule]:
    """The exploration ``spec`` describes: one schedule, or a table of them per subtask name
    (``"*"`` for the others)."""
    if isinstance(spec, Mapping) and "kind" not in spec:
        if "*" not in spec:
            raise ValueError(
                "epsilon: a table per subtask needs a '*' entry for the other subtasks "
                f"(got {sorted(spec)})"
            )
        return {
            str(name): config.schedule(f"epsilon.{name}", value, 0.0, None)
            for name, value in spec.items()
        }
    return config.schedule("epsilon", spec, 0.0, None)


@dataclass(frozen=True, kw_only=True)
class HRLConfig:
    """The settings of the plant's hierarchical learners (``HierarchicalLearner``)."""

    mode: str = "coop"
    """``"single"`` (one AGV learns alone), ``"selfish"`` (every AGV learns its own
    hierarchy, ignoring the others), ``"coop"`` (Cooperative HRL: Root cooperative),
    ``"coop-nav"`` (Root and the navigation subtasks cooperative), ``"com-coop"``
    (COM-Cooperative HRL: Root cooperative behind the MAXQ core's communication level,
    ``learners.maxq.Settings.communicate``). The registered ids set it."""
    alpha: Any = 0.2
    """The learning rate: a number in [0, 1] or a schedule table."""
    epsilon: Any = field(default_factory=lambda: DEFAULT_EPSILON)
    """Exploration: a number, a schedule table (``{"kind": "paper", ...}``), or a table of
    those per subtask name (``"*"`` for the others); ``DEFAULT_EPSILON`` by default."""
    gamma: float = 0.99
    """The discount factor, in [0, 1]."""
    discount: str = "step"
    """``"step"`` (gamma per primitive step, the paper) or ``"time"`` (per second)."""
    exploration: str = "epsilon-greedy"
    """``"epsilon-greedy"`` or ``"softmax"`` (then epsilon is the temperature)."""
    joint: str = "same-task"
    """How cooperative subtasks key joint values: ``"same-task"`` (how many other AGVs run
    the subtask being valued) or ``"full"`` (the ordered tuple of what every other AGV
    runs); see ``learners.agv.build_graph``."""
    legal_only: bool = True
    """Offer primitives only where they can act (``learners.agv.build_graph``)."""
    first_update: str = "target"
    """``"target"`` (the first update of an entry writes its target) or ``"blend"`` (the
    paper's update from the initial 0) (``learners.maxq.Settings.first_update``)."""
    evaluation_epsilon: float = 0.0
    """The exploration left in evaluation, in [0, 1] (0: greedy)."""
    frozen_unseen: str = "mean"
    """``"mean"``, ``"worst"`` or ``"zero"``: how a frozen agent reads a value it never
    updated (``learners.maxq.Settings.frozen_unseen``)."""
    share_navigation: bool = True
    """All-goals updating of the navigation subtasks (``learners.agv.build_graph``)."""
    root_abstraction: str = "paper"
    """``"paper"``, ``"located"`` or ``"buffers"``: what Root sees
    (``learners.agv.build_graph``)."""
    task_abstraction: str = "located"
    """``"located"`` or ``"end-state"``: what DMi and DAi key their completion values on
    (``learners.agv.build_graph``)."""
    planning: str = "periodic"
    """When to plan on the transitions seen below the root (Dyna-Q,
    ``learners.maxq.HierarchicalAgent.consolidate``): ``"none"`` (never: a saved policy is
    what online learning left), ``"end"`` (when the training run ends, until the tables agree
    with themselves) or ``"periodic"`` (every ``planning_every_s`` while learning, to the
    looser ``PERIODIC_TOLERANCE``, and at the end)."""
    planning_every_s: float = 10000.0
    """With ``planning = "periodic"``, the simulated seconds between two plannings (> 0)."""
    frozen_self_loops: bool = True
    """A frozen agent values repeating a primitive that changed nothing as what it is
    (``learners.maxq.Settings.frozen_self_loops``)."""
    frozen_joint_backoff: bool = True
    """A frozen agent reads a joint value it never updated as the mean of that state's
    values under the teammate contexts it saw
    (``learners.maxq.Settings.frozen_joint_backoff``)."""
    comm_cost: float = 0.0
    """com-coop only: the price of a communication, >= 0
    (``learners.maxq.Settings.comm_cost``)."""
    communicate: str = "learned"
    """com-coop only: ``"learned"``, ``"always"`` or ``"never"``
    (``learners.maxq.Settings.communicate``)."""
    reward: str = "paper"
    """``"paper"``: the plant's reward, +20 per successful load or unload whatever the type;
    ``"mix"``: each success weighted by how far its part type lags the demanded mix
    (``learners.agv_reward``, docs/model.md section 9.6)."""
    mix_window_s: float = 0.0
    """With ``reward = "mix"``, the span in seconds over which the served mix is counted (0:
    the whole run; ``learners.agv_reward.MixReward``)."""

    def __post_init__(self) -> None:
        config.choice("mode", self.mode, MODES)
        config.communication(self.mode, self.comm_cost, self.communicate)
        config.choice("joint", self.joint, JOINT_CONTEXTS)
        config.choice("reward", self.reward, REWARDS)
        config.number("mix_window_s", self.mix_window_s, 0.0, math.inf)
        if self.reward != "mix" and self.mix_window_s != 0.0:
            raise ValueError('mix_window_s is a setting of reward = "mix"')
        config.flag("legal_only", self.legal_only)
        config.choice("planning", self.planning, PLANNING)
        self.learning_settings()  # the core checks the settings it takes
        config.choice("root_abstraction", self.root_abstraction, ROOT_ABSTRACTIONS)
        config.choice("task_abstraction", self.task_abstraction, TASK_ABSTRACTIONS)
        config.flag("share_navigation", self.share_navigation)
        every = config.number("planning_every_s", self.planning_every_s, 0.0, math.inf)
        if self.planning == "periodic" and every <= 0.0:
            raise ValueError(
                f'planning_every_s must be > 0 with planning = "periodic" (got {every})'
            )

    def learning_settings(self) -> Settings:
        """A fresh copy of the MAXQ core's settings these give (a learner owns and toggles
        its copy's ``learning`` and ``exploring``)."""
        return config.hierarchical_settings(
            self,
            epsilon=epsilon_schedules(self.epsilon),
            discount=self.discount,
            exploration=self.exploration,
            frozen_unseen=self.frozen_unseen,
            planning=self.planning != "none",
            frozen_self_loops=config.flag("frozen_self_loops", self.frozen_self_loops),
            frozen_joint_backoff=config.flag("frozen_joint_backoff", self.frozen_joint_backoff),
        )

    def recorded(self) -> dict[str, Any]:
        """What a saved policy keeps: every setting, but the reward's when it is the paper's
        (so the paper's policies read as before) and the communication's outside com-coop."""
        omit = set()
        if self.reward == "paper":
            omit |= {"reward", "mix_window_s"}
        if self.mode != "com-coop":
            omit |= {"comm_cost", "communicate"}
        return config.recorded(self, omit)


@dataclass(frozen=True, kw_only=True)
class FlatQConfig:
    """The settings of the plant's flat Q-learner (``FlatQLearner``)."""

    alpha: Any = 0.2
    """The learning rate: a number in [0, 1] or a schedule table."""
    epsilon: Any = field(default_factory=lambda: PAPER_EPSILON)
    """Exploration: a number or a schedule table (``PAPER_EPSILON`` by default)."""
    gamma: float = 0.99
    """The discount factor per primitive step, in [0, 1]."""
    legal_only: bool = True
    """Offer the primitives the hierarchical learners may choose from, so that the
    comparison is about the hierarchy alone."""

    def __post_init__(self) -> None:
        config.flat_q_schedules(self)
        config.flag("legal_only", self.legal_only)

    def recorded(self) -> dict[str, Any]:
        """What a saved policy keeps: every setting."""
        return config.recorded(self)
