"""The general path's updates, written out: ``_complete`` and ``_share_transition``.

``HierarchicalAgent`` (``learners.maxq.fast``) takes these for ``ReferenceAgent._complete``
and ``ReferenceAgent._share_transition`` (``learners.maxq.agent``): the same updates, with
the value update (``learners.maxq.update.learn``) and the joint-context codes written out
and the common cases (step discounting, with and without a joint context) in loops of their
own. The tests run the reference beside them.

The value update is written out, its products in ``learn``'s order, because calling
``learn`` here was measured to cost 1.8% more instructions per taxi step (``taxi-rate10``,
coop, two taxis, 30,000 steps) and 1.2% per plant step (``coop-hrl`` on ``paper``, 3,000 s),
counted with valgrind's cachegrind on Python 3.11; the reference's own (one loop, ``learn``
and the codes looked up per state) cost 7.8% more per taxi step and 4.9% per plant step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from learners.maxq.core import LOWEST
from learners.maxq.graph import State

if TYPE_CHECKING:
    from learners.maxq.fast import HierarchicalAgent


def complete(
    agent: HierarchicalAgent, depth: int, start: int, state: State, now: float, ended: bool
) -> None:
    """The child of the frame at ``depth`` has ended in ``state``: update equation 9/11.

    Every state visited during the child (trajectory from ``start``) gets
    C(i, s_k, a) <- (1 - alpha) C + alpha gamma^k [C(i, s', a*) + V(a*, s')], the k-th most
    recent discounted by gamma^k (or by gamma^elapsed in continuous time). If the frame
    itself has ended (terminated or aborted), its value after s' is its pseudo-reward.
    """
    frame = agent.stack[depth]
    task_id, pos = frame[0], frame[1]
    if task_id in agent._com_tasks:
        agent._complete_com(depth, start, state, now, ended)
        return
    pseudo, table, children, key_of, per_child, cooperative, records = agent._complete_info[task_id]
    if ended:
        target = pseudo(state) if pseudo is not None else 0.0
        qs = None
    else:
        # The frame goes on: it will choose its next child from these same Q values.
        qs = agent._qs(task_id, state)
        target = max(qs.values()) if qs else 0.0
    settings = agent.settings
    fresh = agent._alpha_from <= now < agent._alpha_until
    alpha = agent._alpha if fresh else agent._alpha_now(now)
    gamma = settings.gamma
    n_children = len(children)
    contexts = agent.contexts.get(depth) if cooperative else None
    size = agent._context_sizes[task_id] if contexts is not None else 1
    states = agent.states
    by_time = settings.discount == "time"
    discount = 1.0
    key_pos = pos if per_child else 0
    own_key = -1
    if qs is not None:
        own_key = key_of(state, key_pos)
        if contexts is not None:
            others = agent._context(task_id)
            codes = agent._codes_cache[task_id].get(others) or agent._codes(task_id, others)
            own_key = own_key * size + codes[pos]
        own_key = own_key * n_children + pos
    replace = agent._replace_first
    stale = False
    get = table.get
    model = agent.tables.model
    # Planning (consolidate) leaves the root and cooperative subtasks alone: their
    # successors are not recorded.
    task_model = model[task_id] if model is not None and records else None
    if contexts is None and not by_time:
        # The common case, written out: step discounting, no joint context.
        for k in range(len(states) - 1, start - 1, -1):
            discount *= gamma
            key = key_of(states[k], key_pos) * n_children + pos
            old = get(key)  # ``learn``, written out (the module's docstring)
            if old is None:
                table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
            else:
                table[key] = old + alpha * (discount * target - old)
            if task_model is not None:
                task_model[key] = (state, discount)
            if key == own_key:
                stale = True
    elif not by_time:
        # Step discounting with joint contexts (a cooperative subtask).
        assert contexts is not None
        codes_of = agent._codes_cache[task_id]
        last_others: tuple[int, ...] | None = None
        last_code = 0
        for k in range(len(states) - 1, start - 1, -1):
            discount *= gamma
            others = contexts[k]
            if others is not last_others:  # runs of states share one context object
                last_others = others
                last_code = (codes_of.get(others) or agent._codes(task_id, others))[pos]
            key = (key_of(states[k], key_pos) * size + last_code) * n_children + pos
            old = get(key)  # ``learn``, written out (the module's docstring)
            if old is None:
                table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
            else:
                table[key] = old + alpha * (discount * target - old)
            if key == own_key:
                stale = True  # an entry s' reads has changed
    else:
        times = agent.times
        last_others = None
        last_code = 0
        for k in range(len(states) - 1, start - 1, -1):
            if by_time:
                discount = gamma ** (now - times[k])
            else:
                discount *= gamma
            key = key_of(states[k], key_pos)
            if contexts is not None:
                others = contexts[k]
                if others is not last_others:  # runs of states share one context object
                    last_others = others
                    last_code = agent._codes(task_id, others)[pos]
                key = key * size + last_code
            key = key * n_children + pos
            old = get(key)  # ``learn``, written out (the module's docstring)
            if old is None:
                table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
            else:
                table[key] = old + alpha * (discount * target - old)
            if task_model is not None:
                task_model[key] = (state, discount)
            if key == own_key:
                stale = True  # an entry s' reads has changed
    if stale and qs is not None and pos in qs:
        # Refresh the one Q value that read the changed entry, before choosing.
        qs[pos] = agent.value(children[pos], state) + table[own_key]
    if not agent._root_level[task_id]:
        agent.tables.version += 1
    agent._fresh_qs = (task_id, state, qs) if qs is not None else None


def share_transition(agent: HierarchicalAgent, frame: list[int], state: State, now: float) -> None:
    """Equation 9 for the last primitive, in every subtask ``frame``'s shares with.

    For each such subtask g the target is g's pseudo-reward if ``state`` ends g,
    else gamma times g's best Q in ``state``; the entry updated is g's completion value
    of the state the primitive started in.
    """
    task_id, last = frame[0], frame[1]
    task = agent.tasks[task_id]
    children = task.children
    n_children = len(children)
    v_tables = agent.tables.v
    child_key = agent._child_key[task_id]
    constant = agent._child_constant_key[task_id]
    if task.options is not None:
        options: Sequence[int] = task.options(state)
    elif task.available is not None:
        available = task.available
        options = [pos for pos in range(n_children) if available(state, pos)]
    else:
        options = range(n_children)
    child_v = [
        v_tables[children[pos]].get(0 if constant[pos] else child_key[pos](state, 0), 0.0)
        for pos in range(n_children)
    ]
    base = task.key(state, 0) * n_children
    key = task.key(agent.states[-1], 0) * n_children + last
    settings = agent.settings
    # Typed: mypy reads float ** float as Any, which would box every product below.
    discount: float
    if settings.discount == "time":
        discount = settings.gamma ** (now - agent.times[-1])
    else:
        discount = settings.gamma
    fresh = agent._alpha_from <= now < agent._alpha_until
    alpha = agent._alpha if fresh else agent._alpha_now(now)
    replace = agent._replace_first
    model = agent.tables.model
    for other, table, other_id in agent._shared[task_id]:
        if other.terminated is not None and other.terminated(state):
            pseudo = other.pseudo_reward
            target = pseudo(state) if pseudo is not None else 0.0
        else:
            get = table.get
            target = LOWEST
            for pos in options:
                q = child_v[pos] + get(base + pos, 0.0)
                if q > target:
                    target = q
            if target == LOWEST:
                target = 0.0  # no option: as max(..., default=0.0)
        old = table.get(key)  # ``learn``, written out (the module's docstring)
        if old is None:
            table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
        else:
            table[key] = old + alpha * (discount * target - old)
        if model is not None:
            model[other_id][key] = (state, discount)
