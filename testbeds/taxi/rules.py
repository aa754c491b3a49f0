"""A non-learning baseline for the multi-agent taxi: nearest waiting passenger, reserved.

The paper compares its taxi learners only with each other; this rule gives them a sane
heuristic to beat, as the industrial rules do on the plant. An empty taxi with no
reservation reserves the nearest waiting passenger no other taxi has reserved (fewest moves
on the walled grid; ties to the lower station index), drives there by a shortest path and
picks it up; a loaded taxi drives its passenger to the destination by a shortest path and
puts it down; a taxi with nothing to do waits. It never makes an illegal move.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbeds.taxi.sim import (
    CELLS,
    DISTANCE,
    MOVES,
    PICK_FIRST,
    STATION_AT,
    STATIONS,
    Action,
    TaxiSim,
)


def _next_moves() -> tuple[tuple[int, ...], ...]:
    """``NEXT[cell][target]``: a move on a shortest path (the first of N, S, E, W that is)."""
    table = []
    for cell in range(CELLS):
        row = []
        for target in range(CELLS):
            best = int(Action.WAIT)
            if cell != target:
                for move in range(4):
                    if DISTANCE[MOVES[cell][move]][target] == DISTANCE[cell][target] - 1:
                        best = move
                        break
            row.append(best)
        table.append(tuple(row))
    return tuple(table)


NEXT = _next_moves()


class NearestPassenger:
    """Nearest waiting passenger with reservations (see the module docstring)."""

    testbed = "taxi"  # the testbed it runs on; the plant refuses it by this

    def __init__(self) -> None:
        self.sim: TaxiSim | None = None
        self.reserved: list[int] = []

    def bind(self, sim: TaxiSim, rng: np.random.Generator) -> None:
        """Start with no reservations; the rule draws no random numbers."""
        self.sim = sim
        self.reserved = [-1] * sim.n

    def act(self, taxi: int, reward: float, now: int) -> int:
        """The taxi's next action."""
        sim = self.sim
        assert sim is not None
        pos = sim.pos[taxi]
        carry = sim.carry[taxi]
        if carry:
            target = STATIONS[carry - 1]
            return int(Action.PUTDOWN) if pos == target else NEXT[pos][target]
        reserved = self.reserved
        station = sim.station
        mine = reserved[taxi]
        if mine < 0 or not station[mine]:
            mine = -1
            best = CELLS
            for s in range(4):
                if station[s] and s not in reserved:
                    distance = DISTANCE[pos][STATIONS[s]]
                    if distance < best:
                        mine, best = s, distance
            reserved[taxi] = mine
        if mine < 0:
            return int(Action.WAIT)
        if STATION_AT[pos] == mine:
            reserved[taxi] = -1
            return PICK_FIRST + mine
        return NEXT[pos][STATIONS[mine]]

    def stats(self) -> dict[str, Any]:
        """Nothing learned; the rule's reservations at the end."""
        return {"reserved_at_end": list(self.reserved)}
