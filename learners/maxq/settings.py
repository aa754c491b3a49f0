"""The learning settings of a hierarchical agent and the choices they allow."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from learners.schedules import Constant, Schedule

COMMUNICATION = ("free", "learned", "always", "never")
"""How agents learn what their teammates do at a cooperative subtask (``Settings``)."""

FROZEN_UNSEEN = ("mean", "worst", "zero")
"""How a frozen agent reads a completion value it never updated (``Settings``)."""

FIRST_UPDATES = ("blend", "target")
"""How the first update of a value entry treats the entry's initial 0 (``Settings``)."""


@dataclass(kw_only=True)
class Settings:
    """Learning settings of a hierarchical agent.

    ``first_update``, ``evaluation_epsilon`` and ``planning`` have no default here: each
    domain's learner states its own, once, in its config dataclass (the plant's
    ``learners.agv_config.HRLConfig``, the taxi's and the trash task's in their testbeds).

    Attributes:
        alpha: learning-rate schedule.
        epsilon: exploration schedule, or per subtask name (key ``"*"`` for the rest).
        gamma: discount factor.
        discount: ``"step"`` (gamma per primitive step, the paper) or ``"time"`` (gamma per
            unit of the domain's clock: continuous-time discounting).
        exploration: ``"epsilon-greedy"`` or ``"softmax"`` (then epsilon is the temperature).
        learning: update the tables (off in evaluation).
        exploring: explore with ``epsilon`` (off in evaluation).
        evaluation_epsilon: the exploration left when not exploring: a frozen tabular
            policy can hold untried (zero-valued, so attractive) choices that it would never
            learn to leave, and loop for ever; a little randomness, as in DQN's evaluation
            protocol (epsilon 0.05 there), breaks such loops. 0 for a purely greedy policy.
        first_update: ``"blend"`` (the paper's update from the initial 0: an entry updated
            once holds alpha times its target, so a rarely visited entry stays optimistic
            for many visits) or ``"target"`` (the first update writes the target itself,
            as a sample average would; later ones blend with alpha). The initial 0 still
            drives exploration; it just does not linger in what a frozen policy reads.
        communicate: ``"free"``: Cooperative HRL, every agent sees what its teammates do
            in U_l (a broadcast that costs nothing). Otherwise COM-Cooperative HRL (the
            paper's section 5.2), a communication level below every cooperative subtask:
            before choosing there an agent decides to Communicate (ask every teammate for its
            current subtask in U_l, then choose with the joint completion values) or not
            (choose with its own, selfish completion values, ``Tables.n``). ``"learned"``
            decides by comparing Q(i, s, Com) - comm_cost with Q(i, s, NotCom) (epsilon-
            greedily); ``"always"`` and ``"never"`` force the choice. See
            ``learners.maxq.communication`` for what an agent knows of its teammates.
        comm_cost: the price of one communication, >= 0. Rewards are negative costs, so it
            enters as -comm_cost: the agent communicates when Q(Com) - comm_cost beats
            Q(NotCom) (the paper's Q(Com) + ComCost with ComCost <= 0), and the value an
            agent backs up at Root includes the cost of the communication it would make
            there. It is an internal charge: the domain's rewards and measures are unchanged.
        abort_without_update: a subtask cut short because a subtask above it terminated
            learns nothing from that end (True); False gives it its pseudo-reward as if it
            had terminated itself, which teaches it that its goal is nearer than it is.
        frozen_unseen: how a frozen agent reads a completion value it never updated:
            ``"mean"``, ``"worst"`` or ``"zero"`` (``FrozenRules._unseen_completion``).
        frozen_self_loops: a frozen agent whose primitive child left its state exactly as it
            was values doing it again as what it is if nothing else changes: that
            primitive's value once, then the best other choice (``FrozenRules.
            _self_loop_qs``). Without it a frozen greedy agent that idles where nothing changes
            idles for ever, however cheap its tables say idling is.
        planning: while learning, record the last successor of every completion entry
            (``Tables.model``), so that ``HierarchicalAgent.consolidate`` can plan on it
            (Dyna-Q's deterministic model, Sutton and Barto section 8.2, swept to a fixed
            point below the root). When to plan is the domain learner's choice.
        frozen_joint_backoff: a frozen agent reading a joint completion value it never
            updated (a cooperative subtask's state seen, but never with the teammates doing
            what they do now) reads the mean of that state's values over the teammate
            contexts it did see, and applies ``frozen_unseen`` only to a state it never saw
            under any context (``FrozenRules._joint_backoff``).
    """

    alpha: Schedule = field(default_factory=lambda: Constant(0.2))
    epsilon: Schedule | dict[str, Schedule] = field(default_factory=lambda: Constant(0.1))
    gamma: float = 0.99
    discount: str = "step"
    exploration: str = "epsilon-greedy"
    learning: bool = True
    exploring: bool = True
    evaluation_epsilon: float
    first_update: str
    communicate: str = "free"
    comm_cost: float = 0.0
    frozen_unseen: str = "mean"
    abort_without_update: bool = True
    planning: bool
    frozen_self_loops: bool = True
    frozen_joint_backoff: bool = True

    def __post_init__(self) -> None:
        if self.discount not in ("step", "time"):
            raise ValueError(f"discount must be 'step' or 'time' (got {self.discount!r})")
        if self.exploration not in ("epsilon-greedy", "softmax"):
            raise ValueError(
                f"exploration must be 'epsilon-greedy' or 'softmax' (got {self.exploration!r})"
            )
        if self.frozen_unseen not in FROZEN_UNSEEN:
            raise ValueError(
                f"frozen_unseen must be one of {', '.join(FROZEN_UNSEEN)} "
                f"(got {self.frozen_unseen!r})"
            )
        if self.first_update not in FIRST_UPDATES:
            raise ValueError(
                f"first_update must be one of {', '.join(FIRST_UPDATES)} "
                f"(got {self.first_update!r})"
            )
        if not isinstance(self.planning, bool):
            raise ValueError(f"planning must be true or false (got {self.planning!r})")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1] (got {self.gamma})")
        if self.communicate not in COMMUNICATION:
            raise ValueError(
                f"communicate must be one of {', '.join(COMMUNICATION)} "
                f"(got {self.communicate!r})"
            )
        if not (math.isfinite(self.comm_cost) and self.comm_cost >= 0.0):
            raise ValueError(f"comm_cost must be a finite number >= 0 (got {self.comm_cost})")
