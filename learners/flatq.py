"""Flat tabular Q-learning over whole states: the paper's non-hierarchical baseline."""

from __future__ import annotations

import sys
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np

from learners.schedules import Schedule


class FlatQ:
    """One-step Q-learning: Q(s,a) <- (1 - alpha) Q + alpha (r + gamma max_a' Q(s', a')).

    States are tuples of ints (any length, fixed per domain); only visited states are stored.

    Args:
        n_actions: size of the action space.
        alpha: learning-rate schedule.
        epsilon: exploration schedule (epsilon-greedy).
        gamma: discount per step.
        rng: the learner's random stream.
        available: ``available(state, action)`` masks actions that cannot act at all.
    """

    def __init__(
        self,
        *,
        n_actions: int,
        alpha: Schedule,
        epsilon: Schedule,
        gamma: float,
        rng: np.random.Generator,
        available: Callable[[Any, int], bool] | None = None,
    ) -> None:
        self.n_actions = n_actions
        self.alpha = alpha
        self.epsilon = epsilon
        self.gamma = gamma
        self.rng = rng
        self.available = available
        self.table: dict[Hashable, list[float]] = {}
        self.learning = True
        self.exploring = True
        # As in learners.maxq.Settings: a frozen table can loop on untried choices.
        self.evaluation_epsilon = 0.01
        self._last: tuple[Hashable, int] | None = None
        self._uniforms: list[float] = []

    def _uniform(self) -> float:
        if not self._uniforms:
            self._uniforms = self.rng.random(1024).tolist()
        return self._uniforms.pop()

    def _options(self, state: Any) -> list[int]:
        if self.available is None:
            return list(range(self.n_actions))
        return [a for a in range(self.n_actions) if self.available(state, a)]

    def _row(self, state: Hashable) -> list[float]:
        row = self.table.get(state)
        if row is None:
            row = self.table[state] = [0.0] * self.n_actions
        return row

    def step(self, state: Hashable, reward: float, now: float) -> int:
        """Learn from the last action's reward, arriving in ``state``; return the next action."""
        options = self._options(state)
        row = self.table.get(state)
        if self._last is not None and self.learning:
            last_state, last_action = self._last
            best_next = max(row[a] for a in options) if row is not None else 0.0
            last_row = self._row(last_state)
            alpha = self.alpha.value(now)
            last_row[last_action] += alpha * (
                reward + self.gamma * best_next - last_row[last_action]
            )
            row = self.table.get(state)
        epsilon = self.epsilon.value(now) if self.exploring else self.evaluation_epsilon
        if row is None or (epsilon > 0.0 and self._uniform() < epsilon):
            action = options[int(self._uniform() * len(options))]
        else:
            best = max(row[a] for a in options)
            ties = [a for a in options if row[a] == best]
            action = ties[0] if len(ties) == 1 else ties[int(self._uniform() * len(ties))]
        self._last = (state, action)
        return action

    def finish(self, reward: float, now: float, *, terminal: bool) -> None:
        """End an episode: a terminal state has value 0; a cut-off one learns nothing more."""
        if self._last is not None and self.learning and terminal:
            last_state, last_action = self._last
            row = self._row(last_state)
            row[last_action] += self.alpha.value(now) * (reward - row[last_action])
        self._last = None

    def entries(self) -> int:
        """Stored Q values."""
        return len(self.table) * self.n_actions

    def nbytes(self) -> int:
        """Memory held by the table: dict, state keys and value rows."""
        total = sys.getsizeof(self.table)
        for key, row in self.table.items():
            total += sys.getsizeof(key) + sys.getsizeof(row) + 24 * len(row)
        return total

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The table as a states array and a values array (for ``numpy.savez``)."""
        states = np.array(list(self.table.keys()), dtype=np.int64)
        values = np.array(list(self.table.values()), dtype=np.float64)
        return {"flat:states": states, "flat:values": values}

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Replace the table with one from ``to_arrays``."""
        states, values = arrays["flat:states"], arrays["flat:values"]
        if values.ndim != 2 or values.shape[1] != self.n_actions:
            raise ValueError(
                f"policy has {values.shape[-1]} actions per state, this learner {self.n_actions}"
            )
        self.table = {
            tuple(state): list(row)
            for state, row in zip(states.tolist(), values.tolist(), strict=True)
        }
