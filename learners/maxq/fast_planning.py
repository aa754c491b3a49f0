"""Planning, written out: ``Planning.consolidate`` with what a sweep cannot change read once.

``HierarchicalAgent`` (``learners.maxq.fast``) takes ``consolidate`` here for the reference's
(``learners.maxq.planning``): the same sweeps, entries and order, the same targets bit for
bit, and the same number of sweeps. What makes it cheaper is what a sweep cannot change:

* the recorded successors, their discounts, and so whether each ends its subtask and at
  what pseudo-reward, the keys its Q values read and the positions that may be chosen in it
  (the model is only written by steps, never by planning);
* the primitives' values (planning writes completion values only);
* the values of a subtask's children in a successor, as long as no table below the subtask
  has moved since they were read (a child's value reads its descendants' tables alone, and
  the task graph has no cycles).

So a navigation entry's target is a loop over at most three stored numbers, and a DMi or
DAi entry's reads its children's values again only after a sweep moved a table below it.
The tests (``tests/learners/test_fast_paths.py``) plan the same tables both ways and require
the same tables and sweep counts.

Only a learning agent's planning is written out (the reference says to plan while learning;
unseen values then read 0); a frozen agent's, any subtask with joint values, and a dense
table under a subtask that is not a plain leaf (navigation with ``legal_only`` off) take the
reference's path. Two sweeps do the work, one per storage: ``_sweep_dense`` over a plain
leaf's dense table (navigation's), ``_sweep_dict`` over a dict (the DMi and DAi tables, and a
plain leaf's held as a dict).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

from learners.maxq.dense import DenseTable
from learners.maxq.graph import State
from learners.maxq.planning import Planning
from learners.maxq.tables import Table

if TYPE_CHECKING:
    from learners.maxq.fast import HierarchicalAgent


Entry = tuple[int, float, float | None, tuple[tuple[int, int], ...] | None]
"""A planned entry (``_plan``): its key, the successor's discount, the fixed target where the
successor ends the subtask (else None), and the terms of its Q values in the successor, one
``(slot, c_key)`` per child that may be chosen, the Q value ``read[slot] + table[c_key]``
(None where the target is fixed)."""

LeafEntry = tuple[int, float, float | None, int, tuple[int, ...]]
"""A plain leaf's entry over a dense table, in the form its sweep reads fastest: key,
discount, fixed target, the successor's key base and its options, the Q value of option
``pos`` ``read[pos] + table[base + pos]``. Tuples of numbers alone, which the garbage
collector stops tracking; navigation's models hold the most entries."""


def consolidate(agent: HierarchicalAgent, *, sweeps: int = 200, tolerance: float = 1e-6) -> int:
    """``Planning.consolidate`` (its docstring says what planning does), written out."""
    model = agent.tables.model
    if model is None or not agent.settings.learning:
        return Planning.consolidate(agent, sweeps=sweeps, tolerance=tolerance)
    tasks = agent.tasks
    if any(
        entries and (tasks[t].cooperative or t in agent._com_tasks)
        for t, entries in enumerate(model)
    ):
        return Planning.consolidate(agent, sweeps=sweeps, tolerance=tolerance)
    if any(
        entries and agent._plain_leaf[t] is None and isinstance(agent.tables.c[t], DenseTable)
        for t, entries in enumerate(model)
    ):
        # A dense table under a subtask that is not a plain leaf: navigation with
        # ``legal_only`` off. No sweep is written out for it.
        return Planning.consolidate(agent, sweeps=sweeps, tolerance=tolerance)
    height: dict[int, int] = {}

    def height_of(task_id: int) -> int:
        if task_id not in height:
            children = tasks[task_id].children
            height[task_id] = 1 + max(map(height_of, children)) if children else 0
        return height[task_id]

    # Leaves first, so that a parent's targets read its children's new values (as the
    # reference orders them: ``sorted`` is stable).
    order = sorted((task_id for task_id, entries in enumerate(model) if entries), key=height_of)
    planned = set(order)
    below = {task_id: _descendants(agent, task_id) & planned for task_id in order}
    plans = [_plan(agent, task_id) for task_id in order]
    # ``clock`` counts the task loops that moved a table; ``moved_at[t]`` is the last one
    # that moved t's, ``read_at[t]`` the clock when t's children's values were read.
    clock = 0
    moved_at = dict.fromkeys(order, 0)
    read_at = dict.fromkeys(order, -1)
    tables = agent.tables
    done = 0
    while done < sweeps:
        done += 1
        moved = 0.0
        for task_id, (table, entries, slots, read) in zip(order, plans, strict=True):
            if slots is not None:
                stale = read_at[task_id] < max((moved_at[d] for d in below[task_id]), default=0)
                if stale or read_at[task_id] < 0:
                    # A table below has moved since the children's values were read: read
                    # them afresh, the tables as they are now.
                    read[:] = [_slot_value(agent, slot) for slot in slots]
                    read_at[task_id] = clock
            if isinstance(table, DenseTable):
                change, changed = _sweep_dense(table, entries, read)
            else:
                change, changed = _sweep_dict(table, entries, read)
            if change > moved:
                moved = change
            # The reference moves the version once per entry; nothing here reads it between.
            tables.version += len(entries)
            if changed:
                clock += 1
                moved_at[task_id] = clock
        if moved <= tolerance:
            break
    return done


def _sweep_dense(table: DenseTable, entries: list[Any], read: list[float]) -> tuple[float, bool]:
    """One sweep of a plain leaf's entries over a dense table (navigation's,
    ``learners.maxq.dense``), its vectors read and written directly: the largest change, and
    whether any entry moved."""
    cells = table.slots
    seen = table.seen
    moved = 0.0
    changed = False
    for entry in entries:
        # The entry's parts, typed, so that the loop runs on unboxed numbers.
        key, discount, fixed, base, options = cast(LeafEntry, entry)
        if fixed is not None:
            target = fixed
        elif options:
            # max(qs.values()) of ``_qs``'s values, in its order; an unseen cell holds 0.0.
            target = -math.inf
            first = True
            for i in range(len(options)):
                pos = options[i]
                q = read[pos] + cells[base + pos]
                if first or q > target:
                    target, first = q, False
        else:
            target = 0.0
        new = discount * target
        if seen[key]:
            was = cells[key]
            change = abs(new - was)
            if not changed and not _same(new, was):
                changed = True
        else:
            change = 0.0
            changed = True
            seen[key] = True
            table.order.append(key)
        if change > moved:
            moved = change
        cells[key] = new
    return moved, changed


def _sweep_dict(
    table: dict[int, float], entries: list[Any], read: list[float]
) -> tuple[float, bool]:
    """One sweep of any other subtask's entries (the DMi and DAi tables, and a plain leaf's
    not held densely), as ``_sweep_dense``."""
    moved = 0.0
    changed = False
    for entry in entries:
        key, discount, fixed, terms = cast(Entry, entry)
        if fixed is not None:
            target = fixed
        elif terms:
            target = -math.inf
            first = True
            for term in terms:
                q = read[term[0]] + table.get(term[1], 0.0)
                if first or q > target:
                    target, first = q, False
        else:
            target = 0.0
        new = discount * target
        old = table.get(key)
        change = abs(new - (new if old is None else old))
        if change > moved:
            moved = change
        if not changed and not _same(new, old):
            changed = True
        table[key] = new
    return moved, changed


def _same(new: float, old: float | None) -> bool:
    """Whether ``new`` is ``old`` bit for bit (0.0 and -0.0 differ; neither is ever NaN)."""
    if old is None or new != old:
        return False
    return new != 0.0 or math.copysign(1.0, new) == math.copysign(1.0, old)


def _descendants(agent: HierarchicalAgent, task_id: int) -> set[int]:
    """Every subtask below ``task_id``."""
    found: set[int] = set()
    stack = list(agent.tasks[task_id].children)
    while stack:
        child = stack.pop()
        if child not in found:
            found.add(child)
            stack.extend(agent.tasks[child].children)
    return found


class Kept:
    """What planning keeps of one subtask's recorded entries from one call to the next.

    An entry's reading depends on its record alone (the successor and its discount), so it
    is kept while the model holds the very same record object (a step that records again
    makes a new one). What its Q values read that may move between calls (the children's
    values, primitives' included) is never kept: entries name slots of ``slots``, which
    every call reads afresh.
    """

    __slots__ = ("entries", "general", "slot_at", "slots")

    def __init__(self) -> None:
        self.entries: dict[int, tuple[tuple[State, float], tuple[Any, ...]]] = {}
        self.slots: list[tuple[Any, ...]] = []
        self.slot_at: dict[tuple[Any, ...], int] = {}
        # A subtask with a child valued by state (not a plain leaf): its slots would grow
        # with the states seen, so it keeps nothing from one call to the next.
        self.general = False


def _plan(
    agent: HierarchicalAgent, task_id: int
) -> tuple[Table, list[Any], list[tuple[Any, ...]] | None, list[float]]:
    """What a sweep reads of ``task_id``'s recorded entries, in the model's order:
    ``(table, entries, slots, read)``, each entry an ``Entry`` whose terms ``(slot, c_key)``
    name a child that may be chosen by the index in ``read`` of its V and the key of its
    completion value. ``fixed`` is the target where the successor ends the subtask (its
    pseudo-reward, else 0), None elsewhere.

    A plain leaf (``HierarchicalAgent._plain_leaf``): ``slots`` is None and ``read`` its
    children's V (the one key 0 each), which planning cannot move; over a dense table each
    entry is a ``LeafEntry`` instead, which ``_sweep_dense`` reads. Any other subtask:
    ``read`` holds the values of what ``slots`` name (``_slot_value``), read by the sweeps.
    """
    task = agent.tasks[task_id]
    table = agent.tables.c[task_id]
    terminated = task.terminated
    pseudo = task.pseudo_reward
    model = agent.tables.model
    assert model is not None
    plain = agent._plain_leaf[task_id]
    kept = agent._planned.get(task_id)
    if kept is None or kept.general:
        kept = agent._planned[task_id] = Kept()
    known = kept.entries

    def fixed_of(successor: State) -> float | None:
        if terminated is not None and terminated(successor):
            return pseudo(successor) if pseudo is not None else 0.0
        return None

    entries: list[Any] = []
    if plain is not None:
        n_children, child_values = plain.n_children, plain.child_values
        dense = isinstance(table, DenseTable)
        options_of, key_of = plain.options, plain.key
        for key, record in model[task_id].items():
            last = known.get(key)
            if last is not None and last[0] is record:
                entries.append(last[1])
                continue
            successor, discount = record
            fixed = fixed_of(successor)
            entry: LeafEntry | Entry
            if fixed is None:
                base = key_of(successor, 0) * n_children
                options = tuple(options_of(successor))
            else:
                base, options = 0, ()
            if dense:
                entry = (key, discount, fixed, base, options)
            else:
                entry = (key, discount, fixed, tuple([(pos, base + pos) for pos in options]))
            known[key] = (record, entry)
            entries.append(entry)
        return table, entries, None, [v.get(0, 0.0) for v in child_values]
    slots, slot_at = kept.slots, kept.slot_at
    for key, record in model[task_id].items():
        last = known.get(key)
        if last is not None and last[0] is record:
            entries.append(last[1])
            continue
        successor, discount = record
        fixed = fixed_of(successor)
        terms: tuple[tuple[int, int], ...] | None = None
        if fixed is None:
            found: list[tuple[int, int]] = []
            for slot, c_key in _child_terms(agent, task_id, successor):
                index = slot_at.get(slot)
                if index is None:
                    index = slot_at[slot] = len(slots)
                    slots.append(slot)
                    kept.general = kept.general or slot[0] == "value"
                found.append((index, c_key))
            terms = tuple(found)
        task_entry: Entry = (key, discount, fixed, terms)
        known[key] = (record, task_entry)
        entries.append(task_entry)
    return table, entries, slots, []


def _child_terms(
    agent: HierarchicalAgent, task_id: int, state: State
) -> list[tuple[tuple[Any, ...], int]]:
    """Per child that may be chosen in ``state``, in ``_qs``'s order, what its Q value reads,
    as ``HierarchicalAgent._qs`` reads it while learning for a subtask with no joint values
    (the Q value is V(a, s) + C(i, s, a), unseen entries reading 0): ``(slot, c_key)``,
    ``slot`` what ``_slot_value`` reads for the child's V and ``c_key`` the key of
    C(i, s, a)."""
    (
        children,
        n_children,
        _,
        key,
        per_child,
        _,
        options,
        available,
        primitive,
        child_key,
        _,
    ) = agent._qs_info[task_id]
    if options is not None:
        positions: Sequence[int] = options(state)
    elif available is not None:
        positions = [pos for pos in range(n_children) if available(state, pos)]
    else:
        positions = range(n_children)
    own = 0 if per_child else key(state, 0)
    terms: list[tuple[tuple[Any, ...], int]] = []
    for pos in positions:
        child = children[pos]
        slot: tuple[Any, ...]
        if primitive[pos]:
            slot = ("primitive", child, child_key[pos](state, 0))
        else:
            blocked = agent._start_blocked[child]
            if blocked is not None and blocked(state):
                continue
            plain = agent._plain_leaf[child]
            terminated = agent._terminated[child]
            if plain is not None and terminated is not None and terminated(state):
                slot = ("ended",)  # ``value`` of a subtask that has ended: 0
            elif plain is not None:
                # ``value`` of a plain leaf while learning (``fast_steps.leaf_best``).
                base = plain.key(state, 0) * plain.n_children
                slot = ("leaf", child, base, tuple(plain.options(state)))
            else:
                slot = ("value", child, state)
        k = key(state, pos) if per_child else own
        terms.append((slot, k * n_children + pos))
    return terms


def _slot_value(agent: HierarchicalAgent, slot: tuple[Any, ...]) -> float:
    """A composite child's value V(a, s) as ``HierarchicalAgent.value`` reads it while
    learning, the tables as they are now (``_child_terms`` made ``slot``)."""
    kind = slot[0]
    if kind == "primitive":
        return agent.tables.v[slot[1]].get(slot[2], 0.0)  # untried: 0 while learning
    if kind == "ended":
        return 0.0
    if kind == "value":
        return agent.value(slot[1], slot[2], {})
    _, child, base, options = slot
    plain = agent._plain_leaf[child]
    assert plain is not None
    child_values, table, dense = plain.child_values, plain.table, plain.dense
    best = -math.inf  # ``fast_steps.leaf_best``: 0 where no child may be chosen
    if dense is not None:
        cells = dense.slots
        for pos in options:
            q = child_values[pos].get(0, 0.0) + cells[base + pos]
            if q > best:
                best = q
    else:
        for pos in options:
            q = child_values[pos].get(0, 0.0) + table.get(base + pos, 0.0)
            if q > best:
                best = q
    return 0.0 if best == -math.inf else best
