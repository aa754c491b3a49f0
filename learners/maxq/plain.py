"""What the fast paths read of a plain leaf (navigation), typed.

A plain leaf is a non-cooperative subtask of primitives with one V key each and an
``options`` function, whose key does not depend on the child: navigation, whose every move
also updates the subtasks it shares its transitions with (``Subtask.shares_with``). These
classes hold what ``fast_steps.plain_leaf_step``, ``fast_steps.leaf_best``, ``fast`` and
``fast_planning`` read of one, with their types: compiled (``setup.py``), the tables are read
as dicts and the values as floats, not as objects of unknown type.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from learners.maxq.dense import DenseTable
from learners.maxq.graph import State
from learners.maxq.tables import Table


class SharedWith:
    """A subtask that a plain leaf shares its transitions with.

    Attributes:
        task_id: the subtask's id.
        terminated: its termination predicate (None: it never terminates).
        pseudo: its pseudo-reward at termination (None: 0).
        table: its completion values, ``Tables.c[task_id]``.
        ended: where the subtask declares ``terminated_by_key``, per state key of the
            leaf whether ``terminated`` holds there: 1, 0, or -1 until first asked; else None.
    """

    def __init__(
        self,
        task_id: int,
        terminated: Callable[[State], bool] | None,
        pseudo: Callable[[State], float] | None,
        table: DenseTable,
        keys: int = 0,
    ) -> None:
        self.task_id = task_id
        self.terminated = terminated
        self.pseudo = pseudo
        self.table = table
        self.ended: list[int] | None = [-1] * keys if keys > 0 else None


class PlainLeaf:
    """A plain leaf's parts (``HierarchicalAgent._plain_leaf``).

    Attributes:
        task_id: the leaf's id.
        n_children: its number of children.
        child_values: each child's V table (one key, 0), by position.
        options: the positions that may be chosen in a state (``Subtask.options``).
        key: the leaf's state abstraction (``Subtask.key``; it ignores the position).
        table: the leaf's completion values, ``Tables.c[task_id]``.
        dense: the same table where it is a ``DenseTable`` (it is where the leaf shares its
            transitions), else None.
        actions: each child's primitive action code, by position.
        children: the children's ids.
        shared: the subtasks it shares its transitions with, in ``shares_with``'s order.
    """

    def __init__(
        self,
        task_id: int,
        child_values: list[dict[int, float]],
        options: Callable[[State], Sequence[int]],
        key: Callable[[State, int], int],
        table: Table,
        actions: list[int],
        children: tuple[int, ...],
        shared: list[SharedWith],
    ) -> None:
        self.task_id = task_id
        self.n_children = len(children)
        self.child_values = child_values
        self.options = options
        self.key = key
        self.table = table
        self.dense = table if isinstance(table, DenseTable) else None
        self.actions = actions
        self.children = children
        self.shared = shared
