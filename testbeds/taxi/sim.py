"""The multi-agent taxi's simulator: the grid, the taxis, the passengers (the paper's Section 6).

Dietterich's 5 x 5 grid with its walls and stations R, G, Y, B; ``taxis`` taxis move at once,
one primitive action each per step; passengers arrive at the stations at the scenario's rate,
in the whole grid or at each station (its ``arrivals``), each wanting one of the other three
stations. What the paper leaves open, decided here (and in ``docs/testbeds.md``):

* Taxis may share a cell (the paper's state has no collisions; Dietterich's grid has none).
* A station holds at most one waiting passenger: an arrival at an occupied station is refused
  (counted as ``passengers_refused``), so the station's status stays one destination.
* Within a step the taxis act one after another, in an order that rotates every step
  (taxi ``t % n`` first), so no taxi always wins a contested passenger.
* Arrivals come first in a step: a taxi already at the station may pick the passenger up in
  the same step, with a wait of 0 steps.
* Rewards follow Dietterich: ``reward.step`` for every action (waiting included),
  ``reward.delivery`` more for a put-down at the destination, ``reward.illegal`` instead of
  the step cost for a pick-up or put-down that cannot happen where the taxi is.
* A passenger's waiting time runs from its arrival to its pick-up.

The controller protocol (what a taxi dispatcher or learner implements)::

    bind(sim: TaxiSim, rng: numpy.random.Generator) -> None
    act(taxi: int, reward: float, now: int) -> int   # one of the ten Action codes

``act`` is called once per taxi per step with what the taxi's previous action earned; it
reads the grid's state from ``sim`` (``pos``, ``carry``, ``station``).
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any

import numpy as np

from testbeds.taxi.scenario import TaxiScenario

SIZE = 5
CELLS = SIZE * SIZE
STATIONS = (0 * 5 + 0, 0 * 5 + 4, 4 * 5 + 0, 4 * 5 + 3)
"""R, G, Y, B as cells ``row * 5 + column``, row 0 at the top."""
STATION_NAMES = "RGYB"
STATION_AT = tuple(STATIONS.index(cell) if cell in STATIONS else -1 for cell in range(CELLS))
"""Per cell, the station there (0-3) or -1."""


class Action(IntEnum):
    """A taxi's ten primitive actions (the paper's flat action set)."""

    NORTH = 0
    SOUTH = 1
    EAST = 2
    WEST = 3
    WAIT = 4
    PUTDOWN = 5
    PICK_R = 6
    PICK_G = 7
    PICK_Y = 8
    PICK_B = 9


N_ACTIONS = len(Action)
PICK_FIRST = int(Action.PICK_R)

# A move east from (row, col) is blocked if (row, col) is here; west from col + 1.
_WALLS_EAST = {(0, 1), (1, 1), (3, 0), (3, 2), (4, 0), (4, 2)}


def _moves() -> tuple[tuple[int, int, int, int], ...]:
    table = []
    for cell in range(CELLS):
        row, col = divmod(cell, SIZE)
        north = cell - SIZE if row > 0 else cell
        south = cell + SIZE if row < SIZE - 1 else cell
        east = cell if col == SIZE - 1 or (row, col) in _WALLS_EAST else cell + 1
        west = cell if col == 0 or (row, col - 1) in _WALLS_EAST else cell - 1
        table.append((north, south, east, west))
    return tuple(table)


MOVES = _moves()
"""``MOVES[cell][a]``: the cell a move ``a`` (NORTH, SOUTH, EAST, WEST) leads to."""


def _distances() -> tuple[tuple[int, ...], ...]:
    """All-pairs shortest path lengths on the walled grid (breadth-first)."""
    rows = []
    for source in range(CELLS):
        dist = [-1] * CELLS
        dist[source] = 0
        frontier = [source]
        while frontier:
            nxt = []
            for cell in frontier:
                for target in MOVES[cell]:
                    if dist[target] < 0:
                        dist[target] = dist[cell] + 1
                        nxt.append(target)
            frontier = nxt
        rows.append(tuple(dist))
    return tuple(rows)


DISTANCE = _distances()
"""``DISTANCE[a][b]``: fewest moves from cell a to cell b."""

TIMESERIES_COLUMNS = (
    "t_steps",
    "throughput_per_5000_steps",
    "delivered",
    "arrived",
    "refused",
    "refused_share",
    "mean_wait_steps",
    "reward",
)
"""Columns of a taxi run's ``timeseries.csv``; one row per ``metrics.window_steps``."""


class TaxiSim:
    """The grid, the taxis and the passengers, stepped by :meth:`run`.

    Attributes:
        pos: per taxi, its cell.
        carry: per taxi, 0 when empty, else 1 + its passenger's destination station.
        station: per station, 0 when empty, else 1 + its waiting passenger's destination.
        now: steps simulated so far.
    """

    def __init__(self, scenario: TaxiScenario, controller: Any, *, seed: int) -> None:
        self.scenario = scenario
        self.n = scenario.taxis
        streams = np.random.default_rng(np.random.SeedSequence(seed)).spawn(3)
        arrivals, starts, control = streams
        self._arrivals = arrivals
        self._uniforms: list[float] = []
        self.pos = [int(c) for c in starts.integers(CELLS, size=self.n)]
        self.carry = [0] * self.n
        self.station = [0, 0, 0, 0]
        self.arrived_at = [0, 0, 0, 0]
        self.now = 0
        self.rewards = [0.0] * self.n
        # Counters, whole run and current window.
        self.delivered = self.arrived = self.refused = self.illegal = 0
        self.waits: list[int] = []  # per picked-up passenger, in pick-up order
        self.wait_steps: list[int] = []  # the step of each pick-up
        self.delivery_steps: list[int] = []
        self.reward_total = 0.0
        self.rows: list[tuple[float, ...]] = []
        self._window = (0, 0, 0, 0, 0.0)  # delivered, arrived, refused, waits index, reward
        self.controller = controller
        controller.bind(self, control)

    def _uniform(self) -> float:
        if not self._uniforms:
            self._uniforms = self._arrivals.random(3 * 1024).tolist()
        return self._uniforms.pop()

    def _admit(self, where: int, t: int) -> None:
        """A passenger arrives at station ``where`` in step ``t``: it draws its destination
        among the other three and waits there, or is refused if the station is occupied."""
        dest = int(self._uniform() * 3)
        dest += dest >= where
        self.arrived += 1
        if self.station[where]:
            self.refused += 1
        else:
            self.station[where] = dest + 1
            self.arrived_at[where] = t

    def run(self, until: int) -> None:
        """Simulate steps up to (not including) step ``until``."""
        n = self.n
        pos, carry, station, rewards = self.pos, self.carry, self.station, self.rewards
        arrived_at = self.arrived_at
        p_arrival = 1.0 / self.scenario.rate
        r_step = self.scenario.reward.step
        r_delivery = r_step + self.scenario.reward.delivery
        r_illegal = self.scenario.reward.illegal
        window = self.scenario.metrics.window_steps
        act = self.controller.act
        moves = MOVES
        station_at = STATION_AT
        uniform = self._uniform
        waits, wait_steps, delivery_steps = self.waits, self.wait_steps, self.delivery_steps
        per_station = self.scenario.arrivals == "per-station"
        admit = self._admit
        for t in range(self.now, until):
            if per_station:
                # Rule: one draw per station per step, R, G, Y, B in turn; an arrival draws
                # its destination before the next station's draw.
                for where in range(4):
                    if uniform() < p_arrival:
                        admit(where, t)
            elif uniform() < p_arrival:
                admit(int(uniform() * 4), t)
            first = t % n
            for k in range(n):
                i = first + k
                if i >= n:
                    i -= n
                a = act(i, rewards[i], t)
                if a < 4:
                    pos[i] = moves[pos[i]][a]
                    rewards[i] = r_step
                elif a == 4:
                    rewards[i] = r_step
                elif a == 5:
                    here = station_at[pos[i]]
                    if carry[i] and here == carry[i] - 1:
                        carry[i] = 0
                        rewards[i] = r_delivery
                        self.delivered += 1
                        delivery_steps.append(t)
                    else:
                        rewards[i] = r_illegal
                        self.illegal += 1
                else:
                    s = a - PICK_FIRST
                    if not carry[i] and station_at[pos[i]] == s and station[s]:
                        carry[i] = station[s]
                        station[s] = 0
                        waits.append(t - arrived_at[s])
                        wait_steps.append(t)
                        rewards[i] = r_step
                    else:
                        rewards[i] = r_illegal
                        self.illegal += 1
                self.reward_total += rewards[i]
            if (t + 1) % window == 0:
                self._sample(t + 1)
        self.now = max(self.now, until)

    def _sample(self, t: int) -> None:
        delivered, arrived, refused, first_wait, reward = self._window
        waits = self.waits[first_wait:]
        steps = t - (self.rows[-1][0] if self.rows else 0)
        came, turned_away = self.arrived - arrived, self.refused - refused
        self.rows.append(
            (
                float(t),
                (self.delivered - delivered) * 5000.0 / steps,
                float(self.delivered - delivered),
                float(came),
                float(turned_away),
                turned_away / came if came else float("nan"),
                float(np.mean(waits)) if waits else float("nan"),
                self.reward_total - reward,
            )
        )
        self._window = (
            self.delivered,
            self.arrived,
            self.refused,
            len(self.waits),
            self.reward_total,
        )

    def finish(self) -> None:
        """Close the last, partial window (if any steps are in it)."""
        last = self.rows[-1][0] if self.rows else 0
        if self.now > last:
            self._sample(self.now)

    def summary(self) -> dict[str, Any]:
        """The run's figures (``docs/testbeds.md``, "Measures")."""
        steps = self.now
        tail_from = steps - max(1, round(steps * self.scenario.metrics.tail_share))
        tail_steps = steps - tail_from
        tail_delivered = sum(1 for t in self.delivery_steps if t >= tail_from)
        tail_waits = [w for w, t in zip(self.waits, self.wait_steps, strict=True) if t >= tail_from]
        throughput = tail_delivered * 5000.0 / tail_steps if tail_steps else 0.0
        summary: dict[str, Any] = {
            "scenario": self.scenario.name,
            "testbed": "taxi",
            "headline": "throughput_per_5000_steps",
            "headline_value": throughput,
            "measures": ["throughput_per_5000_steps", "mean_wait_steps"],
            "horizon_unit": "steps",
            "steps": steps,
            "taxis": self.n,
            "primitive_actions": steps * self.n,
            "tail_from_step": tail_from,
            "throughput_per_5000_steps": throughput,
            "mean_wait_steps": float(np.mean(tail_waits)) if tail_waits else None,
            "throughput_per_5000_steps_whole_run": self.delivered * 5000.0 / steps
            if steps
            else 0.0,
            "mean_wait_steps_whole_run": float(np.mean(self.waits)) if self.waits else None,
            "passengers_arrived": self.arrived,
            "passengers_refused": self.refused,
            "passengers_picked_up": len(self.waits),
            "passengers_delivered": self.delivered,
            "passengers_waiting_at_end": sum(1 for s in self.station if s),
            "illegal_actions": self.illegal,
            "reward_total": self.reward_total,
        }
        stats = getattr(self.controller, "stats", None)
        share = stats().get("communication_share") if callable(stats) else None
        if share is not None:
            # A COM learner's headline figure, beside the measures (its stats hold the rest).
            summary["communication_share"] = share
        return summary


def check_conservation(sim: TaxiSim) -> None:
    """Every admitted passenger is waiting, riding or delivered (the tests' invariant)."""
    admitted = sim.arrived - sim.refused
    waiting = sum(1 for s in sim.station if s)
    riding = sum(1 for c in sim.carry if c)
    if admitted != waiting + riding + sim.delivered:
        raise AssertionError(
            f"passengers: {admitted} admitted != {waiting} waiting + {riding} riding + "
            f"{sim.delivered} delivered"
        )
