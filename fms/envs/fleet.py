"""The fleet-dispatch formulation: one central dispatcher, deciding at the plant's events.

Most deep-RL work on AGV dispatching poses the problem this way (docs/fleet-dispatch.md): a
dispatcher decides for the whole fleet at the plant's own decision
points, choosing a request (or a rule) for one vehicle at a time, invalid choices masked.
This module holds what the Gymnasium environment (``fms.envs.fleet_env``) and the
in-process policy dispatcher (``dispatchers.policy``) share, so that a policy scores the same
through either:

* the **decisions** (``Decision``): a vehicle needs a task (``FREE``: the plant's
  ``decide``); or a request has opened while vehicles idle or travel empty (``OPENING``: the
  plant's ``request_opened``), asked of each such vehicle in turn, nearest first;
* the **actions**: 0, then one per request slot (slot r is request r of ``fms.actions``:
  material requests DM1..DMn, then assembly requests DA1..DAn), so K = 2n slots;
* the **masks** and **effects** of those actions (``FleetView.mask``, ``FleetView.apply``);
* the **observation**: a fixed-shape float32 vector, every entry in [0, 1], named by
  ``FleetView.feature_names`` (a row per slot, the deciding vehicle's row, a row per other
  vehicle, and the plant's phase of demand).

What an action means:

* at a ``FREE`` decision, 0 idles (the vehicle decides again after one idle action) and
  slot r takes request r: an open one, or one an empty vehicle is on its way to that this
  vehicle reaches in fewer moves (a *take-over*: that vehicle is relieved and decides again
  at the node it reaches, as Bozer and Yen's MOD STTF does);
* at an ``OPENING`` decision, 0 keeps the vehicle on what it is doing (idling, or its way
  to a pick-up) and slot r diverts it to open request r.

This module imports nothing of gymnasium: the dispatcher runs without it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fms.actions import EMPTY, IDLE_TASK
from fms.layout import Layout
from fms.plant import MachineState, Plant
from fms.scenario import Scenario

FREE = 0
"""Decision kind: a vehicle needs a task."""
OPENING = 1
"""Decision kind: a request has opened; may this vehicle (idle or travelling empty) take it?"""

AGE_SCALE_S = 300.0
"""A request's age enters the observation as 1 - exp(-age / AGE_SCALE_S)."""
STOCK_CAP = 10
"""Waiting parts are counted up to STOCK_CAP in the observation (count / STOCK_CAP)."""

SLOT_FEATURES = (
    "available",  # the action of this slot is allowed now (the mask)
    "open",  # the request is open
    "takeover",  # closed, but an empty vehicle on its way to it may be relieved
    "new",  # the request whose opening this decision is about
    "travel",  # moves from the deciding vehicle (its next node) to the pick-up, / max moves
    "carry",  # moves from the pick-up to the drop-off, / max moves
    "age",  # 1 - exp(-seconds open / AGE_SCALE_S); 0 if closed
    "age_rank",  # open requests strictly older, / K; 0 if closed
    "pickup_level",  # unclaimed items at the pick-up: parts / STOCK_CAP, or Pi's share full
    "pickup_room",  # room left there: the warehouse's share free (1 if unbounded), or Pi's
    "drop_level",  # material: Di's share filled or reserved; assembly: 0
    "drop_room",  # material: Di's share free and unreserved; assembly: 1
    "assembly",  # 0 a material request, 1 an assembly request
    "type",  # part type index / (n - 1)
    "nearer",  # other empty, working vehicles strictly nearer the pick-up, / (m - 1)
    "holder_travel",  # the relievable vehicle's moves to the pick-up, / max moves
    "machine_down",  # the machine of the request's type is broken down
)
"""The columns of a slot's row."""

OWN_FEATURES = (
    "opening",  # 1 at an OPENING decision, 0 at a FREE one
    "en_route",  # travelling empty to a pick-up (an OPENING decision only)
    "task_travel",  # then: moves to its own task's pick-up, / max moves
    "to_load",  # moves to Load, / max moves
    "to_unload",  # moves to Unload, / max moves
    "loaded",  # carries a load (only after a breakdown or a failed task)
)
"""The columns of the deciding vehicle's row."""

FLEET_FEATURES = (
    "empty",  # carries nothing
    "part",  # carries a part (neither: an assembly)
    "idle",  # its task is idle
    "divertible",  # may be diverted now (fms.plant's Plant.divertible)
    "broken",  # broken down
    "waiting",  # waiting for a location (zone control)
    "to_load",  # moves from its next node to Load, / max moves
    "to_unload",  # moves from its next node to Unload, / max moves
    "to_me",  # moves from its next node to the deciding vehicle's, / max moves
    "task",  # its task code / K (0 idle)
)
"""The columns of each other vehicle's row (in cyclic order from the deciding vehicle)."""

GLOBAL_FEATURES = (
    "phase",  # the demand phase running now / (phases - 1); 0 without a schedule
    "demand",  # the current arrival rate / the highest of the scenario's phases
    "warmup",  # before the end of the warm-up (not yet measured)
    "stock",  # parts in the warehouse / (STOCK_CAP * n), capped at 1
    "machines_down",  # share of the machines broken down
)
"""The plant-wide columns: the scenario's phase of demand and the plant's load."""


@dataclass(frozen=True, slots=True)
class Decision:
    """One decision of the central dispatcher.

    Attributes:
        kind: ``FREE`` or ``OPENING``.
        agv: the vehicle it is for.
        request: the request that opened (``OPENING``); -1 for ``FREE``.
    """

    kind: int
    agv: int
    request: int = -1


def demand_phases(scenario: Scenario) -> tuple[tuple[float, float], ...]:
    """(from_s, arrival rate per second) of each demand phase, the ``[arrivals]`` one first."""
    arrivals = scenario.arrivals
    phases = [(0.0, 1.0 / arrivals.interarrival_mean_s)]
    phases += [(p.from_s, 1.0 / p.interarrival_mean_s) for p in arrivals.schedule]
    return tuple(phases)


class FleetView:
    """The observation, masks and action effects of the fleet-dispatch formulation.

    One view serves every plant of a scenario (``bind`` each new one), so the spaces are the
    same for every seed: ``n_slots`` is 2n (n the number of part types), ``n_actions``
    ``n_slots + 1`` and ``size`` the observation's length, all fixed by the scenario.

    Nothing in the observation depends on the run's horizon, so an in-process dispatcher,
    which does not know it, sees what the environment shows.

    Args:
        scenario: the plant's parameters.
        layout: its layout.
    """

    def __init__(self, scenario: Scenario, layout: Layout) -> None:
        n = self.n_types = scenario.n_types
        m = self.n_agvs = scenario.agvs.count
        self.n_slots = 2 * n
        self.n_actions = self.n_slots + 1
        distance = layout.distance
        finite = [d for row in distance for d in row if 0 <= d < len(layout.node_ids)]
        self.max_moves = max(max(finite, default=1), 1)
        """The normaliser of every move count: the longest shortest path of the layout."""
        stations = layout.stations
        load, unload = stations["Load"], stations["Unload"]
        self._pickup = [load] * n + [stations[f"P{i + 1}"] for i in range(n)]
        self._dropoff = [stations[f"D{i + 1}"] for i in range(n)] + [unload] * n
        scale = 1.0 / self.max_moves
        self._scale = scale
        legs = zip(self._pickup, self._dropoff, strict=True)
        self._carry = [distance[p][d] * scale for p, d in legs]
        self._type = [(r % n) / (n - 1) if n > 1 else 0.0 for r in range(self.n_slots)]
        self._to_load = [row[load] * scale for row in distance]
        self._to_unload = [row[unload] * scale for row in distance]
        self._distance = distance
        self._input_capacity = scenario.machines.input_capacity
        self._output_capacity = scenario.machines.output_capacity
        self._warehouse_capacity = scenario.arrivals.warehouse_capacity
        self._phases = demand_phases(scenario)
        self._peak_rate = max(rate for _, rate in self._phases)
        self._per_phase = 1.0 / (len(self._phases) - 1) if len(self._phases) > 1 else 0.0
        self._warmup_s = scenario.metrics.warmup_s
        self._others = [[(k + j) % m for j in range(1, m)] for k in range(m)]
        self._static = [
            (self._carry[r], float(r >= n), self._type[r]) for r in range(self.n_slots)
        ]
        self._no_holders = [-1] * self.n_slots
        self._down = int(MachineState.DOWN)
        self._per_other = 1.0 / (m - 1) if m > 1 else 0.0
        self._levels_cache: list[tuple[float, float, float, float]] = []
        self._levels_version = -1
        self._levels_at: Plant | None = None
        self.feature_names: tuple[str, ...] = (
            *(f"slot{r}.{f}" for r in range(self.n_slots) for f in SLOT_FEATURES),
            *(f"own.{f}" for f in OWN_FEATURES),
            *(f"other{j}.{f}" for j in range(1, m) for f in FLEET_FEATURES),
            *(f"plant.{f}" for f in GLOBAL_FEATURES),
        )
        """The name of each observation entry, in order."""
        self.size = len(self.feature_names)
        self.plant: Plant | None = None

    def bind(self, plant: Plant) -> None:
        """Observe ``plant`` from now on (one per episode)."""
        self.plant = plant

    # ------------------------------------------------------------------ decisions

    def candidates(self, request: int) -> list[int]:
        """The vehicles an opening of ``request`` is offered to, in the order they are asked:
        every divertible one, fewest moves from its next node to the pick-up first, then an
        idle one before one on its way, then the lowest id (the order of the reassigning
        rules' choice, docs/model.md section 6.2)."""
        plant = self.plant
        assert plant is not None, "bind() first"
        pickup = self._pickup[request]
        distance = self._distance
        ranked = []
        for k in range(plant.n_agvs):
            if plant.divertible(k):
                moving = plant.agv_task[k] != IDLE_TASK
                ranked.append((distance[plant.agv_next_node(k)][pickup], moving, k))
        ranked.sort()
        return [k for _, _, k in ranked]

    def holders(self, agv: int) -> list[int]:
        """Per slot, the vehicle a ``FREE`` decision of ``agv`` may relieve of that request
        (-1: none): the lowest-id empty vehicle on its way to the closed request's pick-up
        that ``agv`` reaches in fewer moves."""
        plant = self.plant
        assert plant is not None, "bind() first"
        since = plant.request_since
        found = [-1] * self.n_slots
        task = plant.agv_task
        row = self._distance[plant.agv_location[agv]]
        distance = self._distance
        for k in range(plant.n_agvs):
            r = task[k] - 1
            if k == agv or r < 0 or since[r] >= 0.0 or found[r] >= 0:
                continue
            if not plant.divertible(k):
                continue
            pickup = self._pickup[r]
            if row[pickup] < distance[plant.agv_next_node(k)][pickup]:
                found[r] = k
        return found

    def mask(self, decision: Decision, holders: Sequence[int] | None = None) -> list[bool]:
        """Which actions are allowed at ``decision`` (index 0 always)."""
        plant = self.plant
        assert plant is not None, "bind() first"
        since = plant.request_since
        if decision.kind == OPENING:
            return [True, *[s >= 0.0 for s in since]]
        load = plant.agv_load[decision.agv]
        if load != EMPTY:
            # A loaded vehicle (after a breakdown or a task that failed) may only deliver.
            deliver = [False] * self.n_actions
            deliver[0] = deliver[load] = True
            return deliver
        if holders is None:
            holders = self.holders(decision.agv)
        return [True, *[s >= 0.0 or h >= 0 for s, h in zip(since, holders, strict=True)]]

    def apply_opening(self, decision: Decision, action: int) -> None:
        """Carry out ``action`` at an ``OPENING`` decision: divert the vehicle, or not."""
        plant = self.plant
        assert plant is not None, "bind() first"
        if action != 0:
            plant.divert(decision.agv, action)

    def relieve(
        self, decision: Decision, action: int, holders: Sequence[int] | None = None
    ) -> int:
        """The vehicle a ``FREE`` decision's ``action`` takes a request over from (-1: none);
        ``holders`` is ``holders(decision.agv)`` if already known."""
        plant = self.plant
        assert plant is not None, "bind() first"
        if action == 0 or plant.request_since[action - 1] >= 0.0:
            return -1
        if holders is None:
            holders = self.holders(decision.agv)
        holder = holders[action - 1]
        assert holder >= 0, "a take-over the mask rules out"
        return holder

    # ------------------------------------------------------------------ observation

    def observation(
        self, decision: Decision, mask: Sequence[bool], holders: Sequence[int] | None = None
    ) -> np.ndarray:
        """The observation at ``decision`` as a fresh float32 vector (``feature_names``);
        ``holders`` is ``holders(decision.agv)`` if already known (a ``FREE`` decision)."""
        return np.array(self.values(decision, mask, holders), dtype=np.float32)

    def _levels(self) -> list[tuple[float, float, float, float]]:
        """Per slot (pickup_level, pickup_room, drop_level, drop_room), kept until the plant's
        ``levels_version`` moves (many decisions come between two level changes)."""
        plant = self.plant
        assert plant is not None
        if plant.levels_version == self._levels_version and self._levels_at is plant:
            return self._levels_cache
        n = self.n_types
        in_cap = self._input_capacity
        out_cap = self._output_capacity
        wh_cap = self._warehouse_capacity
        levels = []
        for i in range(n):
            waiting = len(plant.warehouse[i]) - plant.warehouse_claimed[i]
            room = (
                1.0 if math.isinf(wh_cap) else max(0.0, wh_cap - len(plant.warehouse[i])) / wh_cap
            )
            filled = len(plant.input_buffer[i]) + plant.input_reserved[i]
            levels.append(
                (
                    (waiting if waiting < STOCK_CAP else STOCK_CAP) / STOCK_CAP,
                    room,
                    filled / in_cap,
                    (in_cap - filled) / in_cap if filled < in_cap else 0.0,
                )
            )
        for i in range(n):
            held = len(plant.output_buffer[i])
            levels.append((held / out_cap, (out_cap - held) / out_cap, 0.0, 1.0))
        self._levels_cache = levels
        self._levels_version = plant.levels_version
        self._levels_at = plant
        return levels

    def values(
        self, decision: Decision, mask: Sequence[bool], holders: Sequence[int] | None = None
    ) -> list[float]:
        """The observation at ``decision`` as a list (``observation`` as a list)."""
        plant = self.plant
        assert plant is not None, "bind() first"
        n = self.n_types
        m = plant.n_agvs
        agv = decision.agv
        now = plant.env.now
        scale = self._scale
        distance = self._distance
        since = plant.request_since
        nodes = [plant.agv_next_node(k) for k in range(m)]
        row = distance[nodes[agv]]
        loads = plant.agv_load
        broken = plant.agv_broken
        tasks = plant.agv_task
        opening = decision.kind == OPENING
        if opening:
            holders = self._no_holders
        elif holders is None:
            holders = self.holders(agv)
        free_rows = [
            distance[nodes[k]] for k in range(m) if k != agv and loads[k] == EMPTY and not broken[k]
        ]
        open_since = sorted(s for s in since if s >= 0.0)
        machine_state = plant.machine_state
        down = self._down
        per_other = self._per_other
        per_slot = 1.0 / self.n_slots
        exp = math.exp
        levels = self._levels()
        pickups = self._pickup
        static = self._static
        new = decision.request if opening else -1
        values: list[float] = []
        for r in range(self.n_slots):
            s = since[r]
            pickup = pickups[r]
            moves = row[pickup]
            holder = holders[r]
            nearer = 0
            for other in free_rows:
                if other[pickup] < moves:
                    nearer += 1
            if s >= 0.0:
                older = 0
                for value in open_since:
                    if value >= s:
                        break
                    older += 1
                timed = (1.0, 0.0, 1.0 - exp((s - now) / AGE_SCALE_S), older * per_slot)
            else:
                timed = (0.0, float(holder >= 0), 0.0, 0.0)
            carry, assembly, kind = static[r]
            values += (
                float(mask[r + 1]),
                timed[0],
                timed[1],
                float(r == new),
                moves * scale,
                carry,
                timed[2],
                timed[3],
                *levels[r],
                assembly,
                kind,
                nearer * per_other,
                distance[nodes[holder]][pickup] * scale if holder >= 0 else 0.0,
                float(machine_state[r % n] == down),
            )
        own_task = tasks[agv]
        en_route = opening and own_task != IDLE_TASK
        here = nodes[agv]
        values += (
            float(opening),
            float(en_route),
            row[pickups[own_task - 1]] * scale if en_route else 0.0,
            self._to_load[here],
            self._to_unload[here],
            float(loads[agv] != EMPTY),
        )
        to_load, to_unload = self._to_load, self._to_unload
        for k in self._others[agv]:
            load = loads[k]
            node = nodes[k]
            values += (
                float(load == EMPTY),
                float(EMPTY < load <= n),
                float(tasks[k] == IDLE_TASK),
                float(plant.divertible(k)),
                float(broken[k]),
                float(plant.agv_waiting(k)),
                to_load[node],
                to_unload[node],
                distance[node][here] * scale,
                max(tasks[k], 0) * per_slot,
            )
        stock = sum(map(len, plant.warehouse))
        phase = self._phase_at(now)
        values += (
            phase * self._per_phase,
            self._phases[phase][1] / self._peak_rate,
            float(now < self._warmup_s),
            min(stock / (STOCK_CAP * n), 1.0),
            sum(state == down for state in machine_state) / n,
        )
        return values

    def _phase_at(self, now: float) -> int:
        phase = 0
        for j, (since, _) in enumerate(self._phases):
            if since <= now:
                phase = j
        return phase
