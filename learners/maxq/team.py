"""The team: what agents know of each other, and the joint contexts their values key on.

Cooperative HRL's communication is free: an agent that chooses at a cooperative subtask
broadcasts it, so every teammate sees it. ``Team.others`` reads the teammates' stacks at a
cooperative subtask's joint depth, ``Team.code`` turns what they run into the joint-context
key of C(i, s, a_others, a) (equation 11), and ``Team.epoch`` counts changes per depth so
that agents may keep a context until it moves.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from learners.maxq.graph import TaskGraph

if TYPE_CHECKING:
    from learners.maxq.core import AgentCore


class Team:
    """What the agents of a team know of each other: the subtasks on their stacks.

    Cooperative HRL's communication is free: an agent that chooses at a cooperative subtask
    broadcasts it, so every teammate sees it. ``others`` is the joint context an agent's
    cooperative subtask keys its values by.
    """

    def __init__(self, graph: TaskGraph, n_agents: int) -> None:
        self.graph = graph
        self.agents: list[AgentCore] = []
        self.n_agents = n_agents
        # Per stack depth, a counter bumped whenever some agent's stack changes there, so
        # agents can cache contexts until it moves.
        self.epoch = [0] * (max(d for d in graph.depth) + 2)
        self._sizes: dict[int, int] = {}  # context_size per subtask: the graph never changes
        # Per cooperative subtask, its U_l members and joint depth (``others``).
        self._watch: dict[int, tuple[dict[int, int], int]] = {}

    def others(self, agent: int, task_id: int) -> tuple[int, ...]:
        """The other agents' current subtasks at ``task_id``'s joint depth, as indices in its
        U_l (-1 where an agent runs none of them), in agent order.

        A primitive child is never pushed on a stack, so an agent executing one (an AGV
        that idles at Root) shows it through its parent frame's chosen child: otherwise a
        teammate that idles would look like one that does nothing at all, and the joint
        count of the idle choice would always be 0.
        """
        known = self._watch.get(task_id)
        if known is None:
            known = self._watch[task_id] = (
                self.graph.joint_values[task_id],
                self.graph.joint_depth(task_id),
            )
        members, depth = known
        subtasks = self.graph.subtasks
        found: list[int] = []
        for other in self.agents:
            if other.index == agent:
                continue
            stack = other.stack
            if depth < len(stack):
                found.append(members.get(stack[depth][0], -1))
            elif depth == len(stack) and stack[-1][1] >= 0:
                parent = subtasks[stack[-1][0]]
                found.append(members.get(parent.children[stack[-1][1]], -1))
            else:
                found.append(-1)
        return tuple(found)

    def code(self, task_id: int, pos: int, others: tuple[int, ...]) -> int:
        """The joint-context key of child ``pos`` of cooperative ``task_id``, given ``others``."""
        joint_key = self.graph.subtasks[task_id].joint_key
        if joint_key is not None:
            return joint_key(pos, others)
        base = len(self.graph.joint_values[task_id]) + 1
        code = 0
        for member in others:
            code = code * base + member + 1
        return code

    def context_size(self, task_id: int) -> int:
        """How many joint contexts a cooperative subtask distinguishes."""
        known = self._sizes.get(task_id)
        if known is not None:
            return known
        task = self.graph.subtasks[task_id]
        if task.joint_key is not None:
            size = task.joint_size
        else:
            size = (len(self.graph.joint_values[task_id]) + 1) ** (self.n_agents - 1)
        self._sizes[task_id] = size
        return size
