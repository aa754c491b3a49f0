"""Random draws the compiled AGV processes take with a native call (docs/model.md section 3.3).

``fms.streams``'s generators (``standard_normals`` and the rest) hand out numpy draws made
``BATCH`` at a time; each ``next`` resumes a Python generator frame. An AGV draws a duration
for every primitive action, and that resumption was a tenth of what a primitive action
costs beyond its one SimPy event. A ``Draws`` holds the same batches and hands out the same
numbers in the same order; compiled (``setup.py``), ``take`` is a C call.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from fms.streams import BATCH


class Draws:
    """Endless draws, one batch at a time, a batch made only when the last is used up.

    Args:
        make_batch: makes the next batch (``BATCH`` draws from one stream, as a list).
    """

    def __init__(self, make_batch: Callable[[], list[float]]) -> None:
        self._make_batch = make_batch
        self._batch: list[float] = []
        self._at = 0

    def take(self) -> float:
        """The next draw."""
        at = self._at
        batch = self._batch
        if at == len(batch):
            batch = self._batch = self._make_batch()
            at = 0
        self._at = at + 1
        return batch[at]

    def __iter__(self) -> Iterator[float]:
        return self

    def __next__(self) -> float:
        return self.take()


def normal_draws(rng: np.random.Generator) -> Draws:
    """Standard normal draws from ``rng``: the numbers ``fms.streams.standard_normals`` gives."""

    def make_batch() -> list[float]:
        batch: list[float] = rng.standard_normal(BATCH).tolist()
        return batch

    return Draws(make_batch)


def exponential_draws(rng: np.random.Generator) -> Draws:
    """Standard exponential draws from ``rng``: the numbers ``fms.streams.exponentials`` gives."""

    def make_batch() -> list[float]:
        batch: list[float] = rng.standard_exponential(BATCH).tolist()
        return batch

    return Draws(make_batch)
