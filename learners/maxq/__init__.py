"""A domain-agnostic MAXQ core: task graphs, hierarchical execution, Cooperative HRL updates.

The paper's framework (Ghavamzadeh, Mahadevan & Makar, sections 2-3), on Dietterich's MAXQ,
one concept per module:

* ``graph``: a ``TaskGraph`` of ``Subtask``s, with termination and initiation predicates,
  pseudo-rewards and state abstractions (projections of the domain state to ``int`` keys);
  primitive subtasks carry the domain's action code.
* ``settings``: the learning ``Settings`` and the choices they allow.
* ``tables``: the learned V and C values (``Tables``) and their encoding in policy files.
* ``team``: what the agents of a ``Team`` see of each other, and the joint contexts
  cooperative subtasks key their completion values C(i, s, a_others, a) on (equation 11).
* ``agent``: ``HierarchicalAgent``, execution with a stack (section 2.4) and Algorithm 1's
  updates.

Under tau_continue each agent decides at its own epochs; a ``Team`` lets agents see each
other's current subtasks (the Cooperative HRL broadcast). The core knows nothing about any
domain: states are opaque to it, every predicate and projection comes from the domain's
graph.
"""

from learners.maxq.agent import HierarchicalAgent, communication_stats
from learners.maxq.graph import State, Subtask, TaskGraph
from learners.maxq.settings import (
    COMMUNICATION,
    FIRST_UPDATES,
    FROZEN_UNSEEN,
    PLANNING,
    Settings,
)
from learners.maxq.tables import Tables
from learners.maxq.team import Team

__all__ = [
    "COMMUNICATION",
    "FIRST_UPDATES",
    "FROZEN_UNSEEN",
    "PLANNING",
    "HierarchicalAgent",
    "Settings",
    "State",
    "Subtask",
    "Tables",
    "TaskGraph",
    "Team",
    "communication_stats",
]
