"""The learned values: V and C tables per subtask, and their encoding in policy files.

Tables are sparse dicts from int keys to floats, only visited entries stored, except the
completion tables of the subtasks that share their transitions (navigation), which are
``DenseTable``s (``learners.maxq.dense``) with a dict's interface. A policy file
(``numpy.savez``) holds each non-empty table as a keys array and a values array; keys wider
than 64 bits are stored as rows of 64-bit limbs.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np

from learners.maxq.dense import DenseModel, DenseTable
from learners.maxq.graph import State, TaskGraph

Table = dict[int, float] | DenseTable
"""A completion table: a dict, or a ``DenseTable`` for the subtasks that share transitions."""

Model = dict[int, tuple[State, float]] | DenseModel
"""A subtask's planning model (``Tables.model``): a dict, or a ``DenseModel`` where its
completion table is dense."""


class Tables:
    """The learned values: sparse dicts from int keys to floats, only visited entries stored
    (navigation's completion values in ``DenseTable``s, read and written as dicts).

    ``v[a]`` holds V(a, s) of primitive ``a``; ``c[i]`` holds C(i, s, child) of composite
    ``i``, keyed ``key * len(children) + child_position``, and for a cooperative subtask
    ``(key * context_size + context) * len(children) + child_position``.
    """

    def __init__(self, graph: TaskGraph) -> None:
        self.graph = graph
        self.v: list[dict[int, float]] = [{} for _ in graph.subtasks]
        # Subtasks that share their transitions (navigation: every move updates every
        # destination's table) hold theirs densely (``learners.maxq.dense``).
        shared = {o for task in graph.subtasks for o in task.shares_with}
        self.c: list[Table] = [
            DenseTable(task.key_size * len(task.children))
            if (task_id in shared or task.shares_with) and not task.cooperative
            else {}
            for task_id, task in enumerate(graph.subtasks)
        ]
        # COM-Cooperative HRL's Not-Communicate values of a cooperative subtask: its own,
        # selfish C(i, s, a), beside the joint ones in ``c`` (empty otherwise).
        self.n: list[dict[int, float]] = [{} for _ in graph.subtasks]
        # The last successor seen of each completion entry of a non-cooperative subtask:
        # model[i][entry] = (s', discount), for HierarchicalAgent.consolidate (Dyna's
        # deterministic model), dense where ``c[i]`` is (``new_model``). None when the
        # agent's settings do not record it.
        self.model: list[Model] | None = None
        # Bumped by every update below the root, so that agents may cache the values of
        # subtasks (which no root-level update changes) until it moves.
        self.version = 0

    def new_model(self) -> list[Model]:
        """An empty planning model: a ``DenseModel`` for each dense completion table."""
        return [DenseModel(c.size) if isinstance(c, DenseTable) else {} for c in self.c]

    def entries(self) -> int:
        """Stored values in all tables."""
        return sum(len(t) for t in (*self.v, *self.c, *self.n))

    def nbytes(self) -> int:
        """Memory held by the tables: dicts, int keys and float values."""
        total = 0
        for table in (*self.v, *self.c, *self.n):
            if isinstance(table, DenseTable):
                total += table.nbytes()
                continue
            total += sys.getsizeof(table)
            for key, value in table.items():
                total += sys.getsizeof(key) + sys.getsizeof(value)
        return total

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """Arrays for ``numpy.savez``: keys and values of every non-empty table.

        Keys are Python ints and never overflow in memory; joint keys over many agents
        (``joint = "full"``) outgrow 64 bits, so a table whose keys do not all fit in int64
        stores them as rows of 64-bit limbs, least significant first (``uint64``, one
        column per limb).
        """
        arrays: dict[str, np.ndarray] = {}
        for kind, tables in (("v", self.v), ("c", self.c), ("n", self.n)):
            for task_id, table in enumerate(tables):
                if table:
                    name = f"{prefix}{kind}:{self.graph.subtasks[task_id].name}"
                    arrays[name + ":keys"] = _keys_array(list(table.keys()))
                    arrays[name + ":values"] = np.fromiter(table.values(), np.float64, len(table))
        return arrays

    def load_arrays(self, arrays: dict[str, np.ndarray], prefix: str) -> None:
        """Replace the tables with those of ``to_arrays`` (names must match this graph).

        The dicts are refilled in place: agents hold references to them.
        """
        names = {task.name: i for i, task in enumerate(self.graph.subtasks)}
        for table in (*self.v, *self.c, *self.n):
            table.clear()
        self.version += 1
        for name, keys in arrays.items():
            if not name.startswith(prefix) or not name.endswith(":keys"):
                continue
            kind, task_name = name[len(prefix) :].split(":")[:2]
            if task_name not in names or kind not in ("v", "c", "n"):
                raise ValueError(f"table {name!r} does not belong to this task graph")
            values = arrays[name[: -len(":keys")] + ":values"]
            target: Sequence[Table] = self.c if kind == "c" else self.v if kind == "v" else self.n
            target[names[task_name]].update(zip(_keys_list(keys), values.tolist(), strict=True))


_INT64_MAX = 2**63 - 1


def _keys_array(keys: list[int]) -> np.ndarray:
    """Non-negative int keys as int64, or as uint64 limb rows when some key needs more."""
    if not keys or max(keys) <= _INT64_MAX:
        return np.array(keys, dtype=np.int64)
    limbs = (max(keys).bit_length() + 63) // 64
    mask = (1 << 64) - 1
    return np.array(
        [[(key >> (64 * i)) & mask for i in range(limbs)] for key in keys], dtype=np.uint64
    )


def _keys_list(keys: np.ndarray) -> list[int]:
    """The inverse of ``_keys_array``."""
    if keys.ndim == 1:
        return [int(key) for key in keys.tolist()]
    return [sum(int(limb) << (64 * i) for i, limb in enumerate(row)) for row in keys.tolist()]
