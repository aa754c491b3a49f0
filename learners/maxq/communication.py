"""The communication level: COM-Cooperative HRL (the paper's section 5.2).

Under ``Settings.communicate`` other than ``"free"`` every cooperative subtask gets a
communication level: before choosing there an agent decides to Communicate (ask every
teammate what it runs in U_l, then choose with the joint completion values) or not (choose
with its own, selfish completion values, ``Tables.n``). ``"learned"`` compares
Q(Com) - comm_cost with Q(NotCom); ``"always"`` and ``"never"`` force the choice. The level
also has its own completion update: the joint values learn from a child chosen after
communicating, the own values from one chosen without.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from learners.maxq.core import AgentCore
from learners.maxq.graph import State
from learners.maxq.planning import Planning
from learners.maxq.settings import Settings
from learners.maxq.update import learn


class Communication(Planning):
    """An agent's communication level at its COM-cooperative subtasks."""

    def belief(self, task_id: int) -> tuple[int, ...]:
        """What this agent believes its teammates run in U_l of COM-cooperative ``task_id``.

        A Communicate decision asks every teammate (Ask), each answers with its current
        subtask (Tell), and the agent chooses with the joint values of those answers; while
        the subtask it chose runs, the teammates keep it told (its trajectory's joint
        contexts are the live ones, as in Cooperative HRL). After that, and through every
        Not-Communicate decision, the belief is what they last told: it changes only when the
        agent asks again. A teammate never asked reads -1 (unknown).
        """
        return self._belief[task_id]

    def _communicate(self, task_id: int, state: State, now: float) -> bool:
        """The communication level: decide whether to ask before choosing at ``task_id``.

        ``"learned"`` compares Q(Com) - comm_cost, with the joint values read for the
        belief (what the teammates last told), with Q(NotCom) from the own values; an
        epsilon-greedy choice with the subtask's exploration, ties broken at random.
        """
        settings = self.settings
        mode = settings.communicate
        if mode == "always":
            com = True
        elif mode == "never":
            com = False
        else:
            joint_qs = self._qs(task_id, state, joint=True, others=self._belief[task_id])
            own_qs = self._qs(task_id, state, joint=False)
            q_com = max(joint_qs.values()) - settings.comm_cost
            q_not = max(own_qs.values())
            epsilon = (
                self._epsilon(task_id, now) if settings.exploring else settings.evaluation_epsilon
            )
            if (epsilon > 0.0 and self._uniform() < epsilon) or q_com == q_not:
                com = self._uniform() < 0.5
            else:
                com = q_com > q_not
        self._communicated[task_id] = com
        self._com_decided = task_id
        self.com_decisions += 1
        if com:
            team = self.team
            assert team is not None
            self.communications += 1
            self.messages += 2 * (team.n_agents - 1)  # an Ask and a Tell per teammate
            self._belief[task_id] = self._context(task_id)
        return com

    def _com_value(self, task_id: int, state: State) -> tuple[float, dict[int, float]]:
        """V(i, s) under the communication level, and the Q values the next choice reads.

        Called after the decision at ``state``: the choice's Q values are those of the
        decision made (joint ones for the told context, or own ones). The backed-up value
        is the best of Q(Com) - comm_cost and Q(NotCom) when the decision is learned, the
        forced one's otherwise.
        """
        settings = self.settings
        qs = self._qs(task_id, state)
        cost = settings.comm_cost
        if settings.communicate == "always":
            return (max(qs.values()) - cost if qs else 0.0), qs
        if settings.communicate == "never":
            return (max(qs.values()) if qs else 0.0), qs
        if self._communicated[task_id]:
            joint_qs, own_qs = qs, self._qs(task_id, state, joint=False)
        else:
            belief = self._belief[task_id]
            joint_qs, own_qs = self._qs(task_id, state, joint=True, others=belief), qs
        if not qs:
            return 0.0, qs
        return max(max(joint_qs.values()) - cost, max(own_qs.values())), qs

    def _complete_com(self, depth: int, start: int, state: State, now: float, ended: bool) -> None:
        """``_complete`` at a COM-cooperative subtask.

        The child chosen after a Communicate decision updates the joint values, with the
        teammates' subtasks at every state of its trajectory; one chosen without updates
        the own values. If the subtask goes on, the communication decision for the next
        choice is made first (so a Communicate answer is known to the value backed up).
        """
        frame = self.stack[depth]
        task_id, pos = frame[0], frame[1]
        task = self.tasks[task_id]
        team = self.team
        assert team is not None
        joint = self._communicated[task_id]
        contexts = self.contexts.get(depth) if joint else None
        if contexts:
            # The teammates kept it told while the child ran: their last answer stays.
            self._belief[task_id] = contexts[-1]
        qs: dict[int, float] | None = None
        if ended:
            target = task.pseudo_reward(state) if task.pseudo_reward is not None else 0.0
        else:
            self._communicate(task_id, state, now)
            target, qs = self._com_value(task_id, state)
        table = self.tables.c[task_id] if joint else self.tables.n[task_id]
        alpha = self._alpha_now(now)
        gamma = self.settings.gamma
        by_time = self.settings.discount == "time"
        n_children = len(task.children)
        size = team.context_size(task_id)
        key_of = task.key
        key_pos = pos if task.key_per_child else 0
        states = self.states
        times = self.times
        discount = 1.0
        for k in range(len(states) - 1, start - 1, -1):
            discount = gamma ** (now - times[k]) if by_time else discount * gamma
            key = key_of(states[k], key_pos)
            if contexts is not None:
                key = key * size + self._codes(task_id, contexts[k])[pos]
            learn(table, key * n_children + pos, target, discount, alpha, self._replace_first)
        if qs is not None and pos in qs:
            # Refresh the one Q value that may read a changed entry, before choosing.
            qs = self._qs(task_id, state)
        if not self._root_level[task_id]:
            self.tables.version += 1
        self._fresh_qs = (task_id, state, qs) if qs is not None else None


def communication_stats(agents: Sequence[AgentCore], settings: Settings) -> dict[str, Any]:
    """What a team of COM-Cooperative agents communicated, for a run's summary (empty under
    free communication): decisions at a communication level, communications, messages, the
    share of decisions that communicated and the cost paid."""
    if settings.communicate == "free":
        return {}
    decisions = sum(agent.com_decisions for agent in agents)
    communications = sum(agent.communications for agent in agents)
    return {
        "communication_decisions": decisions,
        "communications": communications,
        "messages": sum(agent.messages for agent in agents),
        "communication_share": communications / decisions if decisions else None,
        "communication_cost_paid": communications * settings.comm_cost,
    }
