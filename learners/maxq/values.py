"""Reading values: V(i, s) and Q(i, s, a) = V(a, s) + C(i, s, a) from the tables.

A primitive's V is its table's entry; a composite subtask's V is its best Q over the
children that may start in s (0 once it has terminated); a cooperative subtask's C is read
for what the teammates run now (equation 11's joint context), and at a COM-cooperative
subtask from the joint or the own table, as its communication decision says. This is the
reference reading: the fast agent (``learners.maxq.fast``) keeps values it has read, and the
tests check that it reads the same.
"""

from __future__ import annotations

from collections.abc import Sequence

from learners.maxq.frozen import FrozenRules
from learners.maxq.graph import State


class Values(FrozenRules):
    """How an agent reads V and Q from its tables."""

    def value(self, task_id: int, state: State, memo: dict[int, float] | None = None) -> float:
        """V(i, s): a primitive's stored value, or the best Q of a composite subtask.

        ``memo`` holds the values already computed for this same state and tables (subtasks
        shared by several parents, such as NavLoad under every DMi, are valued once).
        """
        task = self.tasks[task_id]
        if self._is_primitive[task_id]:
            return self.tables.v[task_id].get(task.key(state, 0), self._untried(task_id))
        if memo is None:
            memo = {}
        else:
            known = memo.get(task_id)
            if known is not None:
                return known
        if task.terminated is not None and task.terminated(state):
            best = 0.0
        else:
            qs = self._qs(task_id, state, memo)
            best = max(qs.values()) if qs else 0.0
        memo[task_id] = best
        return best

    def q(self, task_id: int, state: State, pos: int) -> float:
        """Q(i, s, a) for the child at ``pos`` (it must be choosable in ``state``)."""
        return self._qs(task_id, state)[pos]

    def _startable(self, task_id: int, state: State) -> bool:
        """Whether a parent may start ``task_id`` in ``state``: its initiation predicate,
        else not terminated; a primitive always."""
        if self._is_primitive[task_id]:
            return True
        task = self.tasks[task_id]
        if task.initiable is not None:
            return task.initiable(state)
        return task.terminated is None or not task.terminated(state)

    def _qs(
        self,
        task_id: int,
        state: State,
        memo: dict[int, float] | None = None,
        *,
        joint: bool | None = None,
        others: tuple[int, ...] | None = None,
    ) -> dict[int, float]:
        """Q(i, s, a) = V(a, s) + C(i, s, a) of every child that may be chosen, by position.

        At a COM-cooperative subtask ``joint`` picks the joint (Communicate) or own
        (Not-Communicate) values, by default those of the choice now running; ``others``
        replaces the teammates' subtasks the joint values are read for.
        """
        (
            children,
            n_children,
            table,
            key,
            per_child,
            cooperative,
            options,
            available,
            primitive,
            child_key,
            v_tables,
        ) = self._qs_info[task_id]
        unseen_key = task_id
        if task_id in self._com_tasks:
            if joint is None:
                joint = self._communicated[task_id]
            if not joint:
                cooperative = False  # Not-Communicate: the agent's own, selfish values
                table = self.tables.n[task_id]
                unseen_key = task_id + len(self.tasks)
        if cooperative:
            size = self._context_sizes[task_id]
            if others is None:
                others = self._context(task_id)
            codes = self._codes(task_id, others)
        unseen = self._unseen_completion(unseen_key)
        backoff = not self.settings.learning and self.settings.frozen_joint_backoff
        if options is not None:
            positions: Sequence[int] = options(state)
        elif available is not None:
            positions = [pos for pos in range(n_children) if available(state, pos)]
        else:
            positions = range(n_children)
        if memo is None:
            memo = {}
        qs: dict[int, float] = {}
        for pos in positions:
            child = children[pos]
            if primitive[pos]:
                v = v_tables[pos].get(child_key[pos](state, 0), self._untried(child))
            elif self._startable(child, state):
                v = self.value(child, state, memo)
            else:
                continue
            k = key(state, pos if per_child else 0)
            if cooperative:
                c = table.get((k * size + codes[pos]) * n_children + pos)
                if c is None:
                    own = k * n_children + pos
                    c = self._joint_backoff(task_id, own, unseen[pos]) if backoff else unseen[pos]
            else:
                c = table.get(k * n_children + pos, unseen[pos])
            qs[pos] = v + c
        return qs
