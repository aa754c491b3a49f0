"""The learners' reward on the plant: the paper's, or weighted by the demanded mix.

The plant pays +20 for every successful load or unload (docs/model.md section 5.3), whatever
the part type, so a learner that runs the cheapest type's cycle alone collects the most. The
score of a throughput-scored plant credits only the demanded mix (section 7.2). The ``"mix"``
reward values a successful action on a part or assembly of type i by how far type i lags:
its success reward times min_j rho_j / rho_i, where rho_j = (delivered_j + 1) / (arrived_j + 1)
is type j's share of its own arrivals delivered over the last ``window_s`` seconds (counts
read at every whole ``STEP_S``; 0: since the start of the run). The most lagging type earns
the full reward, a type served ahead of it less, and when every type is served in proportion
the reward is the paper's. Failures and steps are paid as the plant pays them. A window, not
the whole run: late in a long run no stretch of serving one type moves the run's shares, so
a learner could abandon a type for hours at no cost.

That reward depends on the served mix, which the paper's state does not hold: a learner
that cannot see it would chase a reward it cannot predict. So under the ``"mix"`` reward the
AGV state gains one last field, the most lagging type (``MixReward.lagging``), and Root's
completion values key on whether a child serves it (``learners.agv.build_graph``,
``lag_at_root``). A plant manager reads the same figure off the shop floor: which product
line is furthest behind its orders.
"""

from __future__ import annotations

from collections import deque

from fms.plant import Plant

REWARDS = ("paper", "mix")
"""The learners' ``reward`` settings."""

STEP_S = 60.0
"""How often the window's counts are read, in simulated seconds."""


class MixReward:
    """The ``"mix"`` reward of one plant's learners.

    Args:
        plant: the plant whose counters weigh the reward.
        window_s: the span the served shares are counted over, seconds (0: the whole run).
    """

    def __init__(self, plant: Plant, window_s: float) -> None:
        self.plant = plant
        self.n = plant.n_types
        self.window_s = window_s
        # (time, delivered, arrived) at every whole STEP_S; the oldest one still inside the
        # window is the window's start.
        zero = (0,) * self.n
        self._marks: deque[tuple[float, tuple[int, ...], tuple[int, ...]]] = deque(
            [(0.0, zero, zero)]
        )
        self._next_mark = STEP_S
        self._cached_at = -1.0
        self._ratios_now: list[float] = []

    def _ratios(self) -> list[float]:
        plant = self.plant
        now = plant.env.now
        if now == self._cached_at:
            return self._ratios_now
        delivered, arrived = plant.delivered_by_type, plant.offered_by_type
        marks = self._marks
        if self.window_s > 0:
            while now >= self._next_mark:
                marks.append((self._next_mark, tuple(delivered), tuple(arrived)))
                self._next_mark += STEP_S
            while len(marks) > 1 and marks[1][0] <= now - self.window_s:
                marks.popleft()
        _, d0, a0 = marks[0]
        self._ratios_now = [
            (delivered[j] - d0[j] + 1) / (arrived[j] - a0[j] + 1) for j in range(self.n)
        ]
        self._cached_at = now
        return self._ratios_now

    def lagging(self) -> int:
        """The part type (from 0) with the lowest share of its arrivals delivered so far (the
        lowest type on a tie)."""
        ratios = self._ratios()
        return ratios.index(min(ratios))

    def __call__(self, reward: float, before: int, after: int) -> float:
        """The weighted reward of a primitive that took the AGV's load from ``before`` to
        ``after`` (``fms.actions`` load codes: 0 empty, 1..n a part, n+1..2n an assembly)."""
        if reward <= 0.0 or before == after:
            return reward  # a step, a failure, or nothing loaded or unloaded
        code = after or before
        ratios = self._ratios()
        return reward * min(ratios) / ratios[(code - 1) % self.n]
