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
from typing import overload

from librt.vecs import vec


class DenseTable:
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
        self.order: list[int] = []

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

    def __len__(self) -> int:
        return len(self.order)

    def __bool__(self) -> bool:
        return len(self.order) > 0

    def __iter__(self) -> Iterator[int]:
        return iter(list(self.order))

    def keys(self) -> list[int]:
        """The keys written, in the order first written."""
        return list(self.order)

    def values(self) -> list[float]:
        """Their values, in the same order."""
        slots = self.slots
        return [slots[key] for key in self.order]

    def items(self) -> list[tuple[int, float]]:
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

    def __eq__(self, other: object) -> bool:
        if isinstance(other, DenseTable):
            return dict(self.items()) == dict(other.items())
        if isinstance(other, dict):
            return dict(self.items()) == other
        return NotImplemented

    def __repr__(self) -> str:
        return f"DenseTable({dict(self.items())!r}, size={len(self.slots)})"
