"""The settings of the taxi's learners, stated once: ``TaxiHRLConfig`` and
``TaxiFlatQConfig`` (docs/testbeds.md gives the paper's values they follow)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import learners.config as config
from learners.maxq import Settings

MODES = ("single", "selfish", "coop", "com-coop")
"""The hierarchical taxi learners' modes."""

PAPER_EPSILON = {"kind": "divide-by-self", "start": 0.1, "every": 5000.0}
"""The paper's taxi exploration: 0.1, divided by (1 + epsilon) every 5,000 steps."""


@dataclass(frozen=True, kw_only=True)
class TaxiHRLConfig:
    """The settings of the taxi's hierarchical learners (``TaxiHRL``)."""

    mode: str = "coop"
    """``"single"`` (taxi 0 learns alone; the other taxis wait, parked), ``"selfish"``
    (every taxi its own hierarchy, ignoring the others), ``"coop"`` (Cooperative HRL: Root
    cooperative, what the others do in U_root known for free), ``"com-coop"``
    (COM-Cooperative HRL: the communication level at Root). The registered ids set it."""
    alpha: Any = 0.1
    """The learning rate (the paper's 0.1), a number in [0, 1] or a schedule table."""
    epsilon: Any = field(default_factory=lambda: PAPER_EPSILON)
    """Exploration (the paper's 0.1 divided by 1 + itself every 5,000 steps)."""
    gamma: float = 0.99
    """The discount per step (the paper's best, 0.99), in [0, 1]."""
    comm_cost: float = 0.0
    """com-coop only: the price of one communication, >= 0, charged as a negative reward
    (``learners.maxq.Settings.comm_cost``); the paper's ComCost 0, 1, 5, 10."""
    communicate: str = "learned"
    """com-coop only: ``"learned"`` (the paper), ``"always"`` or ``"never"``
    (``learners.maxq.Settings.communicate``)."""
    root_state: str = "waiting"
    """``"waiting"`` or ``"paper"``: what Root sees (``testbeds.taxi.graph``)."""
    first_update: str = "target"
    """``"target"`` or ``"blend"`` (``learners.maxq.Settings.first_update``)."""
    evaluation_epsilon: float = 0.01
    """The exploration left in evaluation, in [0, 1]."""

    def __post_init__(self) -> None:
        config.choice("mode", self.mode, MODES)
        config.communication(self.mode, self.comm_cost, self.communicate)
        self.learning_settings()  # the core checks the settings it takes

    def learning_settings(self) -> Settings:
        """A fresh copy of the MAXQ core's settings these give."""
        return config.hierarchical_settings(self, planning=False)

    def recorded(self) -> dict[str, Any]:
        """What a saved policy keeps: every setting."""
        return config.recorded(self)


@dataclass(frozen=True, kw_only=True)
class TaxiFlatQConfig:
    """The settings of the taxi's flat Q-learner (``TaxiFlatQ``)."""

    alpha: Any = 0.1
    """The learning rate, a number in [0, 1] or a schedule table."""
    epsilon: Any = field(default_factory=lambda: PAPER_EPSILON)
    """Exploration, a number or a schedule table."""
    gamma: float = 0.99
    """The discount per step, in [0, 1]."""

    def __post_init__(self) -> None:
        config.flat_q_schedules(self)

    def recorded(self) -> dict[str, Any]:
        """What a saved policy keeps: every setting."""
        return config.recorded(self)
