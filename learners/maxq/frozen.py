"""Frozen evaluation: what an agent that no longer learns reads where its tables are silent,
and how it values a choice that changes nothing.

While learning, an untried primitive and an unseen completion entry read 0, MAXQ-Q's
optimism, which makes an agent try what it has not. A frozen agent never finds out, so it
reads them by the rules of ``Settings``: ``frozen_unseen`` for unseen entries,
``frozen_joint_backoff`` for joint entries seen under other teammate contexts, and
``frozen_self_loops`` for a primitive that left the state exactly as it was.
"""

from __future__ import annotations

from collections.abc import Sequence

from learners.maxq.core import AgentCore
from learners.maxq.graph import State


class FrozenRules(AgentCore):
    """The frozen-evaluation rules of an agent (``Settings.frozen_unseen``,
    ``frozen_joint_backoff`` and ``frozen_self_loops``)."""

    def value(self, task_id: int, state: State, memo: dict[int, float] | None = None) -> float:
        """V(i, s) (``learners.maxq.values.Values.value`` overrides this)."""
        raise NotImplementedError

    def _untried(self, primitive: int) -> float:
        """V of a primitive in a state where it was never tried.

        0 while learning: MAXQ-Q's optimism, which makes an agent try what it has not. An
        agent that no longer learns would never find out, so it assumes the worst outcome it
        has seen of that primitive (an illegal pickup's -10 rather than 0): otherwise a
        greedy policy could repeat an untried action for ever.
        """
        if self.settings.learning:
            return 0.0
        worst = self._worst.get(primitive)
        if worst is None:
            values = self.tables.v[primitive].values()
            worst = self._worst[primitive] = min(values) if values else 0.0
        return worst

    def _unseen_completion(self, task_id: int) -> Sequence[float]:
        """Per child position, C of a composite subtask's child in a state (and context)
        where it was never tried.

        0 while learning (optimism, as ``_untried``). A frozen agent never finds out what an
        untried choice is worth, and new seeds reach buffer configurations its training
        never saw, so it reads such an entry as ``Settings.frozen_unseen`` says: ``"mean"``
        (the default), the mean of the values its table holds for that child, a neutral
        prior; ``"worst"``, the worst value the table holds for the subtask, so that tried
        choices are preferred (but an AGV standing where training hardly went may then
        idle for ever); ``"zero"``, the learning-time optimism (an untried choice looks
        better than every tried one and is taken again and again).
        """
        n_tasks = len(self.tasks)
        if self.settings.learning:
            return self._zeros[task_id % n_tasks]
        n_children = len(self.tasks[task_id % n_tasks].children)
        known = self._unseen.get(task_id)
        if known is None:
            # Ids past the graph's stand for a COM subtask's own (Not-Communicate) table.
            table = (self.tables.c if task_id < n_tasks else self.tables.n)[task_id % n_tasks]
            rule = self.settings.frozen_unseen
            if rule == "zero" or not table:
                known = [0.0] * n_children
            elif rule == "worst":
                known = [min(table.values())] * n_children
            else:
                sums = [0.0] * n_children
                counts = [0] * n_children
                for key, value in table.items():
                    sums[key % n_children] += value
                    counts[key % n_children] += 1
                overall = sum(sums) / sum(counts)
                known = [sums[p] / counts[p] if counts[p] else overall for p in range(n_children)]
            self._unseen[task_id] = known
        return known

    def _joint_backoff(self, task_id: int, own: int, fallback: float) -> float:
        """A frozen agent's C at cooperative ``task_id`` for a joint entry it never updated.

        ``own`` is the entry's own-state key times the children plus the child's position,
        the key without the teammates' context. The value read is the mean over the
        contexts under which that state and child were updated: what the agent learned of
        the choice whatever its teammates did, a better guess than a table-wide prior
        (``fallback``, ``Settings.frozen_unseen``), which is read only for a state and
        child never updated under any context. Built once: a frozen agent's tables never
        change.
        """
        means = self._backoff.get(task_id)
        if means is None:
            n_children = len(self.tasks[task_id].children)
            size = self._context_sizes[task_id]
            sums: dict[int, float] = {}
            counts: dict[int, int] = {}
            for key, value in self.tables.c[task_id].items():
                rest, pos = divmod(key, n_children)
                marginal = rest // size * n_children + pos
                sums[marginal] = sums.get(marginal, 0.0) + value
                counts[marginal] = counts.get(marginal, 0) + 1
            means = self._backoff[task_id] = {k: sums[k] / counts[k] for k in sums}
        return means.get(own, fallback)

    def _self_loop(self, state: State, now: float) -> tuple[int, float]:
        """The child of the top frame whose run (a primitive, by a frozen agent) left the
        state exactly as it was, and that run's discount; (-1, 0.0) if there is none, or if
        the rule is off (``Settings.frozen_self_loops``)."""
        if self.settings.frozen_self_loops and self.states and state == self.states[-1]:
            return self.stack[-1][1], self._discount(now, -1)
        return -1, 0.0

    def _self_loop_qs(
        self, task_id: int, state: State, qs: dict[int, float], looped: int, discount: float
    ) -> dict[int, float]:
        """``qs`` with the Q of ``looped`` (a choice in ``qs``, ``_self_loop``) as what it is
        if nothing else changes.

        Run again, it would leave the state so again, so its Q is its value once, then the
        best other choice; repeated for ever it is worth its value / (1 - discount), so
        another choice is taken whenever that is worth more. A frozen table can hold an
        optimistic value for such a choice (an idle learned in a run's first minutes, when
        every value read 0), and with nothing to correct it a greedy agent would repeat it
        for ever.
        """
        best_other = max(q for pos, q in qs.items() if pos != looped)
        once = self.value(self.tasks[task_id].children[looped], state)
        if best_other > once / (1.0 - discount):
            qs = dict(qs)
            qs[looped] = once + discount * best_other
        return qs
