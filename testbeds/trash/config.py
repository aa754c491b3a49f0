"""The settings of the trash task's learners, stated once: ``TrashHRLConfig`` and
``TrashFlatQConfig`` (the paper gives no settings for this task: docs/trash.md section 5)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import learners.config as config
from learners.maxq import Settings

MODES = ("single", "selfish", "coop", "com-coop")
"""The hierarchical trash learners: single-agent HRL (one robot), selfish HRL, Cooperative
HRL, COM-Cooperative HRL (the communication level of the Figure 11 graph at Root)."""

DEFAULT_EPSILON: dict[str, Any] = {"kind": "divide-by-self", "start": 0.2, "every": 5000.0}
"""Exploration: 0.2, then x <- x / (1 + x) every 5,000 steps (the paper's taxi rule; the
paper gives no settings for this task, docs/trash.md section 5)."""


@dataclass(frozen=True, kw_only=True)
class TrashHRLConfig:
    """The settings of the trash task's hierarchical learners (``TrashHRL``)."""

    mode: str = "coop"
    """``"single"`` (one robot, from the scenario's ``robots.single_start``), ``"selfish"``
    (every robot its own hierarchy, blind to the others), ``"coop"`` (Cooperative HRL: Root
    cooperative, what the other robot collects known for free), ``"com-coop"``
    (COM-Cooperative HRL: the communication level at Root). The registered ids set it."""
    alpha: Any = 0.5
    """The learning rate, a number in [0, 1] or a schedule table."""
    epsilon: Any = field(default_factory=lambda: DEFAULT_EPSILON)
    """Exploration, a number or a schedule table (``DEFAULT_EPSILON`` by default)."""
    gamma: float = 1.0
    """The discount per behaviour, in [0, 1]."""
    legal_only: bool = True
    """Offer behaviours only where they act (``testbeds.trash.graph.build_graph``)."""
    share_navigation: bool = True
    """All-goals updating of the navigation subtasks (``testbeds.trash.graph.build_graph``)."""
    first_update: str = "target"
    """``"target"`` or ``"blend"`` (``learners.maxq.Settings.first_update``)."""
    evaluation_epsilon: float = 0.01
    """The exploration left in evaluation, in [0, 1]."""
    comm_cost: float = 0.0
    """com-coop only: the price of one communication, >= 0."""
    communicate: str = "learned"
    """com-coop only: ``"learned"``, ``"always"`` or ``"never"``."""

    def __post_init__(self) -> None:
        config.choice("mode", self.mode, MODES)
        config.communication(self.mode, self.comm_cost, self.communicate)
        config.flag("legal_only", self.legal_only)
        config.flag("share_navigation", self.share_navigation)
        self.learning_settings()  # the core checks the settings it takes

    def learning_settings(self) -> Settings:
        """A fresh copy of the MAXQ core's settings these give."""
        return config.hierarchical_settings(self, planning=False)

    def recorded(self) -> dict[str, Any]:
        """What a saved policy keeps: every setting."""
        return config.recorded(self)


@dataclass(frozen=True, kw_only=True)
class TrashFlatQConfig:
    """The settings of the trash task's flat Q-learner (``TrashFlatQ``)."""

    alpha: Any = 0.5
    """The learning rate, a number in [0, 1] or a schedule table."""
    epsilon: Any = field(default_factory=lambda: DEFAULT_EPSILON)
    """Exploration, a number or a schedule table."""
    gamma: float = 1.0
    """The discount per behaviour, in [0, 1]."""
    legal_only: bool = True
    """Offer only behaviours that act in the view (``testbeds.trash.learners.flat_options``)."""

    def __post_init__(self) -> None:
        config.flat_q_schedules(self)
        config.flag("legal_only", self.legal_only)

    def recorded(self) -> dict[str, Any]:
        """What a saved policy keeps: every setting."""
        return config.recorded(self)
