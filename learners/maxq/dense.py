"""A completion table held densely: a list of floats over the whole key range.

Navigation is the case: every primitive move updates the completion values of every
destination (all-goals updating, ``Subtask.shares_with``), 9 tables on ``paper`` and 17 on
``plant8``, and a dict look-up and a new float per read and write made that update most of
a learner's step (docs/learners.md, "Where a learner's time goes now"). A ``DenseTable``
keeps the values in a list indexed by the key, with a flag per entry for whether it has been
written: an unseen entry reads as the dict's default, and the first write of an entry is
told apart from later ones (``learners.maxq.update.learn``) as with a dict. The compiled
navigation step (``fast_steps.plain_leaf_step``) reads and writes ``slots`` and ``seen``
directly; everything else uses the dict methods below, which behave as a dict's do for the
keys in range, entries in the order they were first written (policy files, sums over a
table), so that a table's contents and every result are the same as with a dict.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any, overload

from librt.vecs import vec


class FirstWritten:
    """What ``DenseTable`` and ``DenseModel`` share: the keys written, in the order first
    written, and the dict methods read off them (``items`` is each store's own).

    Attributes:
        order: the keys written, in the order first written.
    """

    def __init__(self) -> None:
        self.order: list[int] = []

    def items(self) -> list[tuple[int, Any]]:
        """(key, value) of every key written, in the order first written."""
        raise NotImplementedError

    def __len__(self) -> int:
        return len(self.order)

    def __bool__(self) -> bool:
        return len(self.order) > 0

    def __iter__(self) -> Iterator[int]:
        return iter(list(self.order))

    def keys(self) -> list[int]:
        """The keys written, in the order first written."""
        return list(self.order)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, FirstWritten):
            return dict(self.items()) == dict(other.items())
        if isinstance(other, dict):
            return dict(self.items()) == other
        return NotImplemented


class DenseTable(FirstWritten):
    """Values for the int keys ``0 .. size - 1``, with a dict's interface.

    Args:
        size: the number of keys (a subtask's ``key_size`` times its children).

    Attributes:
        slots: each key's value, unboxed (``librt.vecs.vec``); 0.0 where unseen.
        seen: whether each key has been written.
        order: the keys written, in the order first written.
    """

    def __init__(self, size: int) -> None:
        # vec (mypyc's runtime library, librt): unboxed doubles and flags, so that compiled
        # code reads and writes an entry without a float object (docs/learners.md).
        self.slots: vec[float] = vec[float]([0.0] * size)
        self.seen: vec[bool] = vec[bool]([False] * size)
        super().__init__()

    @property
    def size(self) -> int:
        """The number of keys the table holds room for."""
        return len(self.slots)

    def nbytes(self) -> int:
        """Memory held: 8 bytes a key's value, 1 its flag, and the order list with its keys."""
        return 9 * len(self.slots) + sys.getsizeof(self.order) + sum(map(sys.getsizeof, self.order))

    def _check(self, key: int) -> None:
        if not 0 <= key < len(self.slots):
            raise KeyError(f"key {key} outside this dense table's range 0..{len(self.slots) - 1}")

    @overload
    def get(self, key: int) -> float | None: ...
    @overload
    def get(self, key: int, default: float) -> float: ...
    def get(self, key: int, default: float | None = None) -> float | None:
        """The value of ``key``, or ``default`` if it has never been written."""
        if 0 <= key < len(self.slots) and self.seen[key]:
            return self.slots[key]
        return default

    def __getitem__(self, key: int) -> float:
        if 0 <= key < len(self.slots) and self.seen[key]:
            return self.slots[key]
        raise KeyError(key)

    def __setitem__(self, key: int, value: float) -> None:
        self._check(key)
        if not self.seen[key]:
            self.seen[key] = True
            self.order.append(key)
        self.slots[key] = value

    def __contains__(self, key: object) -> bool:
        return isinstance(key, int) and 0 <= key < len(self.slots) and self.seen[key]

    def values(self) -> list[float]:
        """Their values, in the same order."""
        slots = self.slots
        return [slots[key] for key in self.order]

    def items(self) -> list[tuple[int, Any]]:
        """(key, value) of every key written, in the order first written."""
        slots = self.slots
        return [(key, slots[key]) for key in self.order]

    def clear(self) -> None:
        """Forget every value."""
        slots, seen = self.slots, self.seen
        for key in self.order:
            slots[key] = 0.0
            seen[key] = False
        self.order.clear()

    def update(self, pairs: Iterable[tuple[int, float]]) -> None:
        """Write each (key, value) of ``pairs``, in order."""
        for key, value in pairs:
            self[key] = value

    def __repr__(self) -> str:
        return f"DenseTable({dict(self.items())!r}, size={len(self.slots)})"


class DenseModel(FirstWritten):
    """Planning's recorded successors for the int keys ``0 .. size - 1`` (``Tables.model``),
    with a dict's interface, for the subtasks whose completion tables are dense.

    Every navigation move records its successor in the model of every destination (9 on
    ``paper``, 17 on ``plant8``), as it updates their tables; a dict store hashes the key and
    boxes it (docs/learners.md, "Navigation's tables, held densely"). Here a record sits in a
    list at its key (None where nothing is recorded); ``put`` is what the compiled step calls.
    Iteration follows first-record order, as a dict's does, so planning sweeps the entries in
    the same order.

    Args:
        size: the number of keys (as the subtask's ``DenseTable``).

    Attributes:
        records: each key's record, ``(successor, discount)``, or None.
        order: the keys recorded, in the order first recorded.
    """

    def __init__(self, size: int) -> None:
        # Any: the records are stored as they come, with no check of their shape per store.
        self.records: list[Any] = [None] * size
        super().__init__()

    def put(self, key: int, record: Any) -> None:
        """Record ``record`` at ``key`` (``model[key] = record``)."""
        records = self.records
        if records[key] is None:
            self.order.append(key)
        records[key] = record

    def get(self, key: int, default: Any = None) -> Any:
        """The record at ``key``, or ``default``."""
        if 0 <= key < len(self.records):
            record = self.records[key]
            if record is not None:
                return record
        return default

    def __getitem__(self, key: int) -> Any:
        record = self.get(key)
        if record is None:
            raise KeyError(key)
        return record

    def __setitem__(self, key: int, record: Any) -> None:
        if not 0 <= key < len(self.records):
            raise KeyError(f"key {key} outside this dense model's range 0..{len(self.records) - 1}")
        self.put(key, record)

    def __contains__(self, key: object) -> bool:
        return isinstance(key, int) and self.get(key) is not None

    def values(self) -> list[Any]:
        """Their records, in the same order."""
        records = self.records
        return [records[key] for key in self.order]

    def items(self) -> list[tuple[int, Any]]:
        """(key, record) of every key recorded, in the order first recorded."""
        records = self.records
        return [(key, records[key]) for key in self.order]

    def clear(self) -> None:
        """Forget every record."""
        records = self.records
        for key in self.order:
            records[key] = None
        self.order.clear()

    def __repr__(self) -> str:
        return f"DenseModel({dict(self.items())!r}, size={len(self.records)})"
