"""A domain-agnostic MAXQ core: task graphs, hierarchical execution, Cooperative HRL updates.

The paper's framework (Ghavamzadeh, Mahadevan & Makar, sections 2-3), on Dietterich's MAXQ,
one concept per module:

* ``graph``: a ``TaskGraph`` of ``Subtask``s, with termination and initiation predicates,
  pseudo-rewards and state abstractions (projections of the domain state to ``int`` keys);
  primitive subtasks carry the domain's action code.
* ``settings``: the learning ``Settings`` and the choices they allow.
* ``tables``: the learned V and C values (``Tables``) and their encoding in policy files.
* ``update``: the value update (``learn``), Algorithm 1's blend of an entry toward its
  discounted target (equation 9).
* ``team``: what the agents of a ``Team`` see of each other, and the joint contexts
  cooperative subtasks key their completion values C(i, s, a_others, a) on (equation 11).
* ``core``, ``frozen``, ``values``, ``communication``, ``planning`` and ``agent``: an
  agent's state and schedules, the frozen-evaluation rules, how it reads V and Q, the
  COM-Cooperative communication level, planning on a recorded model when training ends, and
  execution with a stack (section 2.4), which ``ReferenceAgent`` brings together as the
  general path.
* ``fast``, ``fast_steps``, ``fast_updates`` and ``fast_planning``: ``HierarchicalAgent``,
  the agent the learners run: the same updates, draws, choices and planning sweeps as
  ``ReferenceAgent``, with values kept and the common steps, the updates and the sweeps
  written out; the tests run the two side by side.

Under tau_continue each agent decides at its own epochs; a ``Team`` lets agents see each
other's current subtasks (the Cooperative HRL broadcast). The core knows nothing about any
domain: states are opaque to it, every predicate and projection comes from the domain's
graph.
"""

from learners.maxq.agent import ReferenceAgent
from learners.maxq.communication import communication_stats
from learners.maxq.fast import HierarchicalAgent
from learners.maxq.graph import State, Subtask, TaskGraph
from learners.maxq.settings import (
    COMMUNICATION,
    FIRST_UPDATES,
    FROZEN_UNSEEN,
    Settings,
)
from learners.maxq.tables import Tables
from learners.maxq.team import Team
from learners.maxq.update import learn

__all__ = [
    "COMMUNICATION",
    "FIRST_UPDATES",
    "FROZEN_UNSEEN",
    "HierarchicalAgent",
    "ReferenceAgent",
    "Settings",
    "State",
    "Subtask",
    "Tables",
    "TaskGraph",
    "Team",
    "communication_stats",
    "learn",
]
