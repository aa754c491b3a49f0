"""The fast steps: the steps agents spend most of their time in, written out.

``HierarchicalAgent.step`` (``learners.maxq.fast``) hands these cases to the functions here,
each making the same updates, draws and choices as ``ReferenceAgent.step``
(``learners.maxq.agent``) with nothing the case does not need:

* ``root_step``: a primitive child of the root has ended (an idle at Root, the taxi's
  Wait): nothing below the root terminates or aborts, and the root goes on;
* ``leaf_step``: a subtask whose children are all primitives goes on after one of them;
* ``plain_leaf_step``: the same for a non-cooperative leaf whose children's V have one key
  each (navigation), with the all-goals updates of the subtasks it shares its transitions
  with.

``leaf_best`` reads a plain leaf's value directly where a parent values its children. The
tests (``tests/learners/test_fast_paths.py``) run the reference beside these and require
the same actions and the same tables, bit for bit. A rule these steps rely on: the one
draw stream refills when fewer than two uniforms are left here, when it is empty elsewhere.

The value update is written out here and in ``HierarchicalAgent.step``, its products in
``learners.maxq.update.learn``'s order, because calling ``learn`` was measured to cost:
3.3% more instructions per taxi step (``taxi-rate10``, coop, two taxis, 30,000 steps) and
5.9% per plant step (``coop-hrl`` on ``paper``, 3,000 s), counted with valgrind's
cachegrind on Python 3.11 (wall time on a loaded 2-core machine varies by more than that).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from learners.maxq.core import LOWEST
from learners.maxq.dense import DenseModel, DenseTable
from learners.maxq.graph import State
from learners.maxq.plain import PlainLeaf
from learners.maxq.tables import Table

if TYPE_CHECKING:
    from learners.maxq.fast import HierarchicalAgent


def leaf_best(plain: PlainLeaf, state: State) -> float:
    """V(i, s) of a plain leaf (``HierarchicalAgent._plain_leaf``) that has not terminated
    in ``state``, while learning: the best of ``_qs``'s values, untried children and unseen
    entries reading 0 (0 where no child may be chosen, as max(..., default=0.0))."""
    base = plain.key(state, 0) * plain.n_children
    child_values = plain.child_values
    dense = plain.dense
    if dense is not None:
        # The dense table's values directly (``learners.maxq.dense``): unseen reads 0.0.
        cells = dense.slots
        best = LOWEST
        for pos in plain.options(state):
            q = child_values[pos].get(0, 0.0) + cells[base + pos]
            if q > best:
                best = q
        return 0.0 if best == LOWEST else best
    table = plain.table
    best = LOWEST
    for pos in plain.options(state):
        q = child_values[pos].get(0, 0.0) + table.get(base + pos, 0.0)
        if q > best:
            best = q
    return 0.0 if best == LOWEST else best


def root_step(agent: HierarchicalAgent, state: State, now: float, alpha: float) -> int:
    """``ReferenceAgent.step`` after a primitive child of the root (an idle at Root):
    nothing below the root terminates or aborts, the root goes on.

    ``_complete`` at the root for the one state the primitive started in, then the
    root's choice (``_choose``), written out: the same update, draws and choice.
    ``alpha`` is the learning rate at ``now`` (``HierarchicalAgent.step`` has just read
    it and learned the primitive's V).
    """
    frame = agent.stack[0]
    root, pos = frame[0], frame[1]
    (
        children,
        n_children,
        table,
        key_of,
        per_child,
        cooperative,
        options_of,
        available,
        primitive,
        child_key,
        v_tables,
    ) = agent._qs_info[root]
    states = agent.states
    if cooperative:
        size = agent._context_sizes[root]
        # What the teammates run now (``_context``, its kept view read here): the same
        # before and after this agent's own choice.
        view = agent._context_cache.get(root)
        team = agent.team
        assert team is not None
        if view is not None and view[0] == team.epoch[agent._joint_depths[root]]:
            others = view[1]
        else:
            others = agent._context(root)
        by_context = agent._codes_cache[root]
        codes = by_context.get(others) or agent._codes(root, others)
    else:
        size = 1
        others = ()
    cached = agent._child_values[root]
    if (
        agent._child_values_cacheable[root]
        and not per_child
        and cached is not None
        and cached[0] == agent.tables.version
        and cached[1] == state
    ):
        # ``_qs`` with the composite children's values known (the usual case: an
        # agent that idles at Root sees the same state again and again).
        known = cached[2]
        if options_of is not None:
            positions: Sequence[int] = options_of(state)
        elif available is not None:
            positions = [p for p in range(n_children) if available(state, p)]
        else:
            positions = range(n_children)
        base = key_of(state, 0) * size
        get = table.get
        qs: dict[int, float] = {}
        for p in positions:
            if primitive[p]:
                v = v_tables[p].get(child_key[p](state, 0), 0.0)  # untried: 0
            elif p in known:
                v = known[p]
            else:
                continue  # not startable in this state
            k = base + codes[p] if cooperative else base
            qs[p] = v + get(k * n_children + p, 0.0)  # unseen: 0
        own_key = ((base + codes[pos]) if cooperative else base) * n_children + pos
    else:
        qs = agent._qs(root, state)
        own_key = key_of(state, pos if per_child else 0)
        if cooperative:
            own_key = own_key * size + codes[pos]
        own_key = own_key * n_children + pos
    target = max(qs.values()) if qs else 0.0
    settings = agent.settings
    # Typed: mypy reads float ** float as Any, which would box every product below.
    discount: float
    if settings.discount == "time":
        discount = settings.gamma ** (now - agent.times[-1])
    else:
        discount = settings.gamma
    # Only the state the primitive started in is on the trajectory (the root keeps
    # nothing older than its current child).
    key = key_of(states[-1], pos if per_child else 0)
    if cooperative:
        visited = agent.contexts[0][-1]
        if visited is others:  # runs of steps share one context object
            key = key * size + codes[pos]
        else:
            key = key * size + (by_context.get(visited) or agent._codes(root, visited))[pos]
    key = key * n_children + pos
    old = table.get(key)  # ``learn``, written out (the module's docstring)
    if old is None:
        table[key] = (1.0 if agent._replace_first and alpha > 0.0 else alpha) * discount * target
    else:
        table[key] = old + alpha * (discount * target - old)
    if key == own_key and len(qs) > 1 and pos in qs:
        # Refresh the one Q value that read the changed entry, before choosing (a lone
        # choice needs no values); the child's V is as ``value`` reads it while
        # learning (the update left it as it was).
        if primitive[pos]:
            v = v_tables[pos].get(child_key[pos](state, 0), 0.0)
        else:
            v = agent.value(children[pos], state)
        qs[pos] = v + table[own_key]
    agent._fresh_qs = None
    if not qs:
        name = agent.tasks[root].name
        raise RuntimeError(f"subtask {name} has no child to choose in state {state!r}")
    choice = next(iter(qs)) if len(qs) == 1 else agent._pick(root, qs, now)
    child = children[choice]
    root_contexts = agent._root_contexts
    if root_contexts is None or not agent._is_primitive[child]:
        states.clear()
        agent.times.clear()
        for values in agent._context_lists:
            values.clear()
        agent.pending = -1
        return agent._descend(state, now, choice)
    # ``_descend`` for a primitive child where only the root is cooperative. The
    # trajectory holds the one state the last child started in (the root keeps nothing
    # older than its current child): the new child's state, time and context replace
    # it in place.
    frame[1] = choice
    if choice != pos and 1 in agent._watched_depths:
        # ``_bump_own(1)``: what teammates see at that depth, this agent's view kept.
        # The same child again changes nothing they see (``Team.others`` reads this
        # frame's choice), so their kept views of this agent stay true without one.
        epoch = agent.team.epoch  # type: ignore[union-attr]
        before = epoch[1]
        epoch[1] = before + 1
        cache = agent._context_cache
        for task_id in agent._watching[1]:
            view = cache.get(task_id)
            if view is not None and view[0] == before:
                cache[task_id] = (before + 1, view[1])
    states[0] = state
    agent.times[0] = now
    root_contexts[0] = others
    agent.pending = child
    agent.primitive_steps += 1
    return agent._actions[child]


def _own_qs(
    values: list[float],
    table: Table,
    dense: DenseTable | None,
    base: int,
    options: Sequence[int],
) -> list[float]:
    """A plain leaf's Q values in a state, by option: each child's V (``values``) plus its
    completion value at ``base + position`` (unseen: 0), read from the dense lists where
    the table is dense."""
    qs: list[float] = []
    if dense is not None:
        cells = dense.slots
        for pos in options:
            qs.append(values[pos] + cells[base + pos])
    else:
        for pos in options:
            qs.append(values[pos] + table.get(base + pos, 0.0))
    return qs


def plain_leaf_step(
    agent: HierarchicalAgent, state: State, now: float, alpha: float, plain: PlainLeaf
) -> int:
    """``leaf_step`` for a non-cooperative leaf whose children's V have one key each
    (navigation): the same updates and choice, with nothing the case does not need, and
    the all-goals updates of ``ReferenceAgent._share_transition``. ``alpha`` is the
    learning rate at ``now`` (``HierarchicalAgent.step`` has just read it), ``plain`` the
    leaf's ``HierarchicalAgent._plain_leaf`` entry."""
    frame = agent.stack[-1]
    last = frame[1]
    n_children = plain.n_children
    table = plain.table
    task_id = plain.task_id
    chosen_from = plain.options(state)
    # A tuple, indexed below (the domains' options functions return one).
    options: tuple[int, ...] = (
        chosen_from if isinstance(chosen_from, tuple) else tuple(chosen_from)
    )
    state_key = plain.key(state, 0)
    base = state_key * n_children
    # Every child's V has the one key 0; no update below changes a V. (A loop, not a
    # comprehension: Python 3.11 runs a comprehension as a call of its own.)
    values: list[float] = []
    for v in plain.child_values:
        values.append(v.get(0, 0.0))
    states = agent.states
    key = plain.key(states[-1], 0) * n_children + last
    settings = agent.settings
    # Typed: mypy reads float ** float as Any, which would box every product below.
    discount: float
    if settings.discount == "time":
        discount = settings.gamma ** (now - agent.times[-1])
    else:
        discount = settings.gamma
    replace = agent._replace_first
    # ``_share_transition``, written out: equation 9 in every subtask this one shares
    # its transitions with, before its own. What every one of them reads the same is read
    # once: each option's V, the first update's factor, and the model's record (one tuple
    # for all: it is never changed in place).
    model = agent.tables.model
    # Any: one Python tuple made here and stored in every model (a typed tuple would be
    # boxed anew at every store).
    record: Any = (state, discount)
    first = 1.0 if replace and alpha > 0.0 else alpha
    lowest = LOWEST
    n_options = len(options)
    for other in plain.shared:
        terminated = other.terminated
        # Whether ``state`` ends the other subtask: kept per state key where the subtask
        # declares that its key decides it (``Subtask.terminated_by_key``).
        ended = other.ended
        if ended is not None:
            flag = ended[state_key]
            if flag < 0:
                flag = 1 if terminated is not None and terminated(state) else 0
                ended[state_key] = flag
            done = flag == 1
        else:
            done = terminated is not None and terminated(state)
        # A shared subtask's table is dense (``learners.maxq.dense``): its lists read and
        # written directly, an unseen entry reading 0.0 as the dict's default did.
        dense = other.table
        slots = dense.slots
        if done:
            pseudo = other.pseudo
            target = pseudo(state) if pseudo is not None else 0.0
        elif n_options:
            target = lowest
            for i in range(n_options):
                pos = options[i]
                q = values[pos] + slots[base + pos]
                if q > target:
                    target = q
        else:
            target = 0.0  # no option: as max(..., default=0.0)
        seen = dense.seen
        if seen[key]:  # ``learn``, written out (the module's docstring)
            old = slots[key]
            slots[key] = old + alpha * (discount * target - old)
        else:
            slots[key] = first * discount * target
            seen[key] = True
            dense.order.append(key)
        if model is not None:
            recorded = model[other.task_id]
            if isinstance(recorded, DenseModel):
                recorded.put(key, record)
            else:
                recorded[key] = record
    if not options:
        name = agent.tasks[task_id].name
        raise RuntimeError(f"subtask {name} has no child to choose in state {state!r}")
    # The leaf's own Q values in s', by option: read once (and again below if the update
    # changes one of them).
    own_dense = plain.dense
    qs = _own_qs(values, table, own_dense, base, options)
    best = LOWEST
    best_pos = -1
    ties = 0
    for i in range(len(qs)):
        q = qs[i]
        if q > best:
            best, best_pos, ties = q, options[i], 1
        elif q == best:
            ties += 1
    # Equation 9 for the one state visited during the primitive (``learn``, written out: the
    # module's docstring).
    if own_dense is not None:
        cells = own_dense.slots
        if own_dense.seen[key]:
            was = cells[key]
            cells[key] = was + alpha * (discount * best - was)
        else:
            cells[key] = discount * best if replace and alpha > 0.0 else alpha * discount * best
            own_dense.seen[key] = True
            own_dense.order.append(key)
    else:
        own = table.get(key)
        if own is None:
            table[key] = discount * best if replace and alpha > 0.0 else alpha * discount * best
        else:
            table[key] = own + alpha * (discount * best - own)
    if model is not None:
        recorded = model[task_id]
        if isinstance(recorded, DenseModel):
            recorded.put(key, record)
        else:
            recorded[key] = record
    agent.tables.version += 1
    if key == base + last and last in options:
        # The update changed an entry s' reads: choose from fresh values.
        qs = _own_qs(values, table, own_dense, base, options)
        best, best_pos, ties = LOWEST, -1, 0
        for i in range(len(qs)):
            q = qs[i]
            if q > best:
                best, best_pos, ties = q, options[i], 1
            elif q == best:
                ties += 1
    if len(options) == 1:
        pos = options[0]
    elif settings.exploration == "epsilon-greedy":
        if settings.exploring:
            known = agent._epsilon_cache.get(task_id)
            if known is not None and known[1] <= now < known[2]:
                epsilon = known[0]
            else:
                epsilon = agent._epsilon(task_id, now)
        else:
            epsilon = settings.evaluation_epsilon
        uniforms = agent._uniforms
        if len(uniforms) < 2:
            uniforms.extend(agent.rng.random(1024).tolist())
        if epsilon > 0.0 and uniforms.pop() < epsilon:
            pos = options[int(uniforms.pop() * len(options))]
        elif ties == 1:
            pos = best_pos
        else:
            tied = [options[i] for i in range(len(qs)) if qs[i] == best]
            pos = tied[int(uniforms.pop() * len(tied))]
    else:
        agent.pending = -1
        pos = agent._choose(task_id, state, now)
    if pos != last and len(agent.stack) in agent._watched_depths:
        agent.team.epoch[len(agent.stack)] += 1  # type: ignore[union-attr]
    frame[1] = pos
    states.append(state)
    agent.times.append(now)
    if agent.contexts:
        agent._record_contexts()
    agent.pending = plain.children[pos]
    agent.primitive_steps += 1
    return plain.actions[pos]


def leaf_step(agent: HierarchicalAgent, state: State, now: float) -> int:
    """``ReferenceAgent.step`` for a frame whose children are all primitives and that goes
    on (the primitive's V already learned).

    The same updates and choice as the general path (``_complete`` then ``_choose``),
    written out for the subtask where agents spend most of their steps.
    """
    frame = agent.stack[-1]
    task_id, last = frame[0], frame[1]
    task = agent.tasks[task_id]
    children = task.children
    n_children = len(children)
    child_key = agent._child_key[task_id]
    constant = agent._child_constant_key[task_id]
    v_tables = agent.tables.v
    table = agent.tables.c[task_id]
    team = agent.team
    cooperative = task.cooperative
    key_of = task.key
    own = key_of(state, 0)
    if task.options is not None:
        options = task.options(state)
    elif task.available is not None:
        available = task.available
        options = [pos for pos in range(n_children) if available(state, pos)]
    else:
        options = range(n_children)
    if not options:
        raise RuntimeError(f"subtask {task.name} has no child to choose in state {state!r}")
    if cooperative:
        assert team is not None
        size = team.context_size(task_id)
        others = agent._context(task_id)
        keys = [
            (own * size + team.code(task_id, p, others)) * n_children + p for p in range(n_children)
        ]
    else:
        base = own * n_children
        keys = None

    def q_of(pos: int) -> float:
        child = children[pos]
        v = v_tables[child].get(0 if constant[pos] else child_key[pos](state, 0), 0.0)
        return v + table.get(keys[pos] if keys is not None else base + pos, 0.0)

    best = LOWEST
    best_pos = -1
    ties = 0
    get = table.get
    for pos in options:
        v_key = 0 if constant[pos] else child_key[pos](state, 0)
        q = v_tables[children[pos]].get(v_key, 0.0) + get(
            keys[pos] if keys is not None else base + pos, 0.0
        )
        if q > best:
            best, best_pos, ties = q, pos, 1
        elif q == best:
            ties += 1
    # Equation 9 for the one state visited during the primitive.
    previous = agent.states[-1]
    if cooperative:
        assert team is not None
        visited = agent.contexts[len(agent.stack) - 1][-1]
        key = (key_of(previous, 0) * size + team.code(task_id, last, visited)) * n_children
        key += last
        own_entry = keys[last]  # type: ignore[index]
    else:
        key = key_of(previous, 0) * n_children + last
        own_entry = base + last
    settings = agent.settings
    # Typed: mypy reads float ** float as Any, which would box every product below.
    discount: float
    if settings.discount == "time":
        discount = settings.gamma ** (now - agent.times[-1])
    else:
        discount = settings.gamma
    old = table.get(key)  # ``learn``, written out (the module's docstring)
    fresh = agent._alpha_from <= now < agent._alpha_until
    alpha = agent._alpha if fresh else agent._alpha_now(now)
    if old is None:
        table[key] = (
            discount * best if agent._replace_first and alpha > 0.0 else alpha * discount * best
        )
    else:
        table[key] = old + alpha * (discount * best - old)
    model = agent.tables.model
    if model is not None and not task.cooperative:
        model[task_id][key] = (state, discount)
    agent.tables.version += 1  # a leaf is never the root
    if key == own_entry and last in options:
        # The update changed an entry s' reads: choose from fresh values.
        best, best_pos, ties = LOWEST, -1, 0
        for pos in options:
            q = q_of(pos)
            if q > best:
                best, best_pos, ties = q, pos, 1
            elif q == best:
                ties += 1
    agent.pending = -1
    # Choose the next primitive (epsilon-greedy or softmax, as in _choose).
    if len(options) == 1:
        pos = options[0]
    elif settings.exploration == "epsilon-greedy":
        epsilon = (
            agent._epsilon(task_id, now) if settings.exploring else settings.evaluation_epsilon
        )
        uniforms = agent._uniforms
        if len(uniforms) < 2:
            uniforms.extend(agent.rng.random(1024).tolist())
        if epsilon > 0.0 and uniforms.pop() < epsilon:
            pos = options[int(uniforms.pop() * len(options))]
        elif ties == 1:
            pos = best_pos
        else:
            tied = [p for p in options if q_of(p) == best]
            pos = tied[int(uniforms.pop() * len(tied))]
    else:
        pos = agent._choose(task_id, state, now)
    if pos != last and len(agent.stack) in agent._watched_depths:
        agent.team.epoch[len(agent.stack)] += 1  # type: ignore[union-attr]
    frame[1] = pos
    child = children[pos]
    agent.states.append(state)
    agent.times.append(now)
    if agent.contexts:
        agent._record_contexts()
    agent.pending = child
    agent.primitive_steps += 1
    return agent._actions[child]
