"""The plant's state: what every part of the model reads and writes, and how it is built.

``PlantState`` holds the warehouse, the machines' buffers, the AGVs and the counters the
metrics read, as lists of plain numbers (the AGV loop runs millions of times and list
indexing is the cheapest access Python has); it also answers the questions deciders ask of it
(open requests, distances) and keeps the time integrals of the levels. The processes that
change the state are in ``fms.plant.requests``, ``fms.plant.machines`` and
``fms.plant.agvs``; ``fms.plant.model.Plant`` puts them together.

Items: a part in the warehouse is its arrival time (a float); once an AGV has loaded it, the
part and later its assembly travel as ``(arrival_time, release_time)``, release being when it
left the warehouse. Both feed the flow-time metrics.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import simpy

from fms.actions import EMPTY, Primitive, n_primitive_actions, n_tasks
from fms.control import Decider, ProcessGenerator
from fms.layout import Layout
from fms.plant.errors import InvariantError
from fms.scenario import Scenario, ScenarioError, check_layout
from fms.streams import (
    RunStreams,
)

Item = tuple[float, float]
"""A part or assembly on its way through the shop: (arrival time, release time)."""


class MachineState(IntEnum):
    """What a machine is doing."""

    STARVED = 0
    BUSY = 1
    BLOCKED = 2
    DOWN = 3


class AgvActivity(IntEnum):
    """Where an AGV's time goes (the time-share metrics)."""

    LOADED_TRAVEL = 0
    EMPTY_TRAVEL = 1
    LOAD_UNLOAD = 2
    IDLE = 3
    FAILED = 4
    WAITING = 5
    BROKEN = 6


@dataclass(frozen=True, slots=True)
class WindowStart:
    """Counters at the end of the warm-up, where the measured window starts.

    Attributes:
        arrived: per type, parts accepted into the warehouse so far.
        offered: per type, parts that arrived so far, refused ones included (the demand).
        started: per type, assemblies the machine has started so far.
        delivered: per type, assemblies unloaded so far.
        in_system_integral: the time integral of parts in the system so far.
    """

    arrived: tuple[int, ...]
    offered: tuple[int, ...]
    started: tuple[int, ...]
    delivered: tuple[int, ...]
    in_system_integral: float


NO_CLAIM = -1
NO_DIVERSION = -1
DECIDE_AGAIN = -2
DIVERSION = "diversion"
"""The cause of the SimPy interrupt that ``Plant.divert`` sends."""
# Plain ints for the hot loops: an enum attribute lookup costs more than a local read.
LOADED_TRAVEL = int(AgvActivity.LOADED_TRAVEL)
EMPTY_TRAVEL = int(AgvActivity.EMPTY_TRAVEL)
LOAD_UNLOAD = int(AgvActivity.LOAD_UNLOAD)
IDLE_TIME = int(AgvActivity.IDLE)
FAILED = int(AgvActivity.FAILED)
BROKEN = int(AgvActivity.BROKEN)
RIGHT = int(Primitive.RIGHT)
UNLOAD = int(Primitive.UNLOAD)
IDLE = int(Primitive.IDLE)
LOAD = int(Primitive.LOAD)


def plain_int(answer: Any) -> Any:
    """An int subclass such as ``Primitive.IDLE`` as a plain int; anything else unchanged."""
    if isinstance(answer, int) and not isinstance(answer, bool):
        return int(answer)
    return answer


def check_truncation(scenario: Scenario) -> None:
    """Refuse a normal duration whose mean lies below the truncation point.

    Durations below ``agvs.min_duration_s`` are drawn again; with the mean below that floor
    almost every draw is, and the run never advances.
    """
    floor = scenario.agvs.min_duration_s
    means = {
        "agvs.primitive_mean_s": scenario.agvs.primitive_mean_s,
        "agvs.idle_mean_s": scenario.agvs.idle_mean_s,
    }
    if scenario.agvs.handling_mean_s > 0:
        means["agvs.handling_mean_s"] = scenario.agvs.handling_mean_s
    for i, mean in enumerate(scenario.machines.assembly_mean_s):
        means[f"machines.assembly_mean_s[{i}]"] = mean
    for key, mean in means.items():
        if mean < floor:
            raise ScenarioError(
                f"{key} ({mean:g} s) is below agvs.min_duration_s ({floor:g} s), where its "
                "normal durations are truncated; almost every draw would be redrawn",
                key=key,
                source=scenario.name,
            )


def edge_means(scenario: Scenario, layout: Layout) -> dict[tuple[int, int], float]:
    """The mean time of a move along each edge ``(a, b)``, in seconds.

    The primitive mean whatever the length when ``agvs.speed_m_s`` is 0 (the paper's model);
    else the edge's length over the speed (docs/model.md §4.6).
    """
    speed = scenario.agvs.speed_m_s
    pm = scenario.agvs.primitive_mean_s
    xy = layout.xy
    return {
        (a, b): math.dist(xy[a], xy[b]) / speed if speed > 0 else pm
        for (a, b) in layout.edge_heading
    }


def default_starts(layout: Layout, count: int) -> list[int]:
    """Start nodes when a scenario gives none: back from Load along the path from Unload.

    The nodes just before Load on the shortest path Unload -> Load, nearest Load first; if
    there are more AGVs than such nodes, the rest go on from the nodes before Unload.
    """
    path = layout.path(layout.stations["Unload"], layout.stations["Load"])[:-1]
    order = list(reversed(path))
    seen = set(order)
    extra = layout.path(layout.stations["Load"], layout.stations["Unload"])[:-1]
    order += [node for node in reversed(extra) if node not in seen]
    order += [node for node in range(len(layout.node_ids)) if node not in set(order)]
    if count > len(order):
        raise ValueError(f"{count} AGVs do not fit on the {len(order)} locations of the layout")
    return order[:count]


class PlantState:
    """The state of one run of the plant, built from its scenario and layout.

    ``fms.plant.Plant`` documents its arguments and the attributes deciders may read.
    """

    def __init__(
        self,
        scenario: Scenario,
        layout: Layout,
        controller: Decider,
        *,
        seed: int,
        debug: bool = False,
    ) -> None:
        self.scenario = scenario
        self.layout = layout
        self.controller = controller
        self.seed = seed
        self.debug = debug
        n = self.n_types = scenario.n_types
        # The scenario's own rules hold by construction; those that need the layout are here.
        check_layout(scenario, layout, source=f"scenario {scenario.name!r}")
        agvs = scenario.agvs
        check_truncation(scenario)
        self.n_agvs = agvs.count
        self.env = simpy.Environment()
        self.streams = RunStreams.from_seed(seed, n_machines=n, n_agvs=agvs.count)

        stations = layout.stations
        self.load_node = stations["Load"]
        self.unload_node = stations["Unload"]
        self.drop_nodes = [stations[f"D{i + 1}"] for i in range(n)]
        self.pick_nodes = [stations[f"P{i + 1}"] for i in range(n)]
        # node -> machine index for Di / Pi, -1 elsewhere: one list lookup on the hot path.
        self._drop_at = [-1] * len(layout.node_ids)
        self._pick_at = [-1] * len(layout.node_ids)
        for i in range(n):
            self._drop_at[self.drop_nodes[i]] = i
            self._pick_at[self.pick_nodes[i]] = i
        # heading after the first hop of a shortest path a -> b.
        self._hop_heading = [
            [int(layout.edge_heading[(a, nh)]) if nh != a else -1 for nh in row]
            for a, row in enumerate(layout.next_hop)
        ]

        # Travel from distance (docs/model.md §4.6): the mean time of the first hop of the
        # router's path a -> b (task level) and of each relative move (primitive level,
        # parallel to layout.branch). Empty when off, so the loops read the primitive mean.
        self.travel_timed = agvs.speed_m_s > 0
        self._hop_mean: list[list[float]] = []
        self._move_mean: list[list[list[float]]] = []
        if self.travel_timed:
            means = edge_means(scenario, layout)
            pm = agvs.primitive_mean_s
            self._hop_mean = [
                [means[(a, nh)] if nh != a else pm for nh in row]
                for a, row in enumerate(layout.next_hop)
            ]
            self._move_mean = [
                [[means[(a, b)] if b >= 0 else pm for b in moves] for moves in per_heading]
                for a, per_heading in enumerate(layout.branch)
            ]

        self.input_capacity = scenario.machines.input_capacity
        self.output_capacity = scenario.machines.output_capacity
        self.warehouse_capacity = scenario.arrivals.warehouse_capacity
        self.warehouse: list[deque[float]] = [deque() for _ in range(n)]
        self.warehouse_claimed = [0] * n
        self.input_buffer: list[deque[Item]] = [deque() for _ in range(n)]
        self.input_reserved = [0] * n
        self.output_buffer: list[deque[Item]] = [deque() for _ in range(n)]
        self.output_claimed = [0] * n
        self.machine_state = [int(MachineState.STARVED)] * n
        self.machine_item: list[Item | None] = [None] * n
        self._machine_wake: list[simpy.Event | None] = [None] * n

        if agvs.start:
            self.agv_location = [layout.index(node) for node in agvs.start]
        else:
            self.agv_location = default_starts(layout, agvs.count)
        self.agv_heading = [self._arrival_heading(loc) for loc in self.agv_location]
        self.agv_load = [EMPTY] * agvs.count
        self.agv_item: list[Item | None] = [None] * agvs.count
        self.agv_task = [-1] * agvs.count
        self.agv_action = [-1] * agvs.count
        self._claim_part = [NO_CLAIM] * agvs.count
        self._claim_slot = [NO_CLAIM] * agvs.count
        self._claim_assembly = [NO_CLAIM] * agvs.count
        self.last_reward = [0.0] * agvs.count
        self.request_since = [-1.0] * (2 * n)
        self.levels_version = 0

        self.zone_control = agvs.zone_control
        self._occupancy = [0] * len(layout.node_ids)
        for loc in self.agv_location:
            self._occupancy[loc] += 1
        if self.zone_control and max(self._occupancy) > 1:
            raise ValueError("zone control needs distinct AGV start locations (agvs.start)")
        self._vacated: list[simpy.Event | None] = [None] * len(layout.node_ids)
        # Zone control: how many AGVs wait to enter each node (read by ``awaited``).
        self._awaiting = [0] * len(layout.node_ids)
        # Breakdowns (docs/model.md §4.7): who is broken now, and how often each failed.
        self.agv_broken = [False] * agvs.count
        self._broken_since = [-1.0] * agvs.count
        self.agv_failures = [0] * agvs.count
        self.machine_failures = [0] * n
        self._waiting_since = [-1.0] * agvs.count

        # --- counters and accumulators read by fms.metrics ---
        self.parts_arrived = 0
        self.parts_rejected = 0
        self.assemblies_delivered = 0
        self.delivery_times: list[float] = []
        self.flow_times: list[float] = []
        self.shop_times: list[float] = []
        self.primitive_actions = [0] * agvs.count
        self.failed_actions = [0] * agvs.count
        self.decisions = [0] * agvs.count
        self.diversions = 0
        self.reward_total = [0.0] * agvs.count
        self.agv_time = [[0.0] * len(AgvActivity) for _ in range(agvs.count)]
        self.agv_node_time = [0.0] * len(layout.node_ids)
        self.machine_time = [[0.0] * len(MachineState) for _ in range(n)]
        self._machine_since = [0.0] * n
        # Time integrals of levels, advanced at every change (see _advance_levels).
        self._levels_at = 0.0
        self.integral_warehouse = 0.0
        self.integral_wip = 0.0
        self.integral_input = [0.0] * n
        self.integral_output = [0.0] * n
        self.max_warehouse = 0
        self.max_input = [0] * n
        self.max_output = [0] * n
        # Per type: parts accepted into the warehouse, assemblies started, assemblies
        # delivered; with their values at the warm-up, what the credited throughput counts.
        # Parts that arrived, refused ones included, are the demand the mix is scored on.
        self.arrived_by_type = [0] * n
        self.offered_by_type = [0] * n
        self.started_by_type = [0] * n
        self.delivered_by_type = [0] * n
        self.at_warmup: WindowStart | None = None

        reward = scenario.reward
        self._r_success = reward.success
        self._r_failure = reward.failure
        self._r_step = reward.step
        self.n_actions = n_primitive_actions(n)
        self.n_task_actions = n_tasks(n)

        # Diversions and request notices (fms.control): a diverted AGV's pending task.
        self._divert_to = [NO_DIVERSION] * agvs.count
        self.held_diversions: list[tuple[int, int | None]] | None = None
        """While a list, ``divert`` appends ``(agv, task)`` to it instead of diverting: a
        caller that runs a controller's ``decide`` to learn its answer (the fleet-dispatch
        environment's mixed rules) makes the diversions later, in its own order."""
        self._opened: list[int] = []
        self._notify: Any = None
        # Set by Plant once the controller is bound: its level, and the AGV processes.
        self._task_level = False
        self._agv_processes: list[simpy.Process] = []

    # ------------------------------------------------------------------ observation helpers

    @property
    def now(self) -> float:
        """Simulated time in seconds."""
        return self.env.now

    def open_requests(self) -> list[int]:
        """Ids of the open requests, in id order (see ``fms.actions`` for the encoding)."""
        since = self.request_since
        return [r for r in range(len(since)) if since[r] >= 0.0]

    def request_pickup_node(self, request: int) -> int:
        """The node where request ``request`` is picked up: Load, or its Pi."""
        n = self.n_types
        return self.load_node if request < n else self.pick_nodes[request - n]

    def request_queue_length(self, request: int) -> int:
        """Unclaimed items waiting at the request's pick-up point (HQF's queue size)."""
        n = self.n_types
        if request < n:
            return len(self.warehouse[request]) - self.warehouse_claimed[request]
        return len(self.output_buffer[request - n]) - self.output_claimed[request - n]

    def request_queue_room(self, request: int) -> float:
        """Room left in the request's pick-up queue (MROQS); inf for an unbounded warehouse."""
        n = self.n_types
        if request < n:
            return self.warehouse_capacity - len(self.warehouse[request])
        return self.output_capacity - len(self.output_buffer[request - n])

    def is_open(self, task: int) -> bool:
        """Whether the request that task code ``task`` serves is open now."""
        return task > 0 and self.request_since[task - 1] >= 0.0

    def distance(self, a: int, b: int) -> int:
        """Moves on the shortest one-way path from node ``a`` to node ``b``."""
        return self.layout.distance[a][b]

    # ------------------------------------------------------------------ claims and requests

    def _advance_levels(self) -> None:
        """Integrate every tracked level up to now; call before any level changes."""
        now = self.env.now
        dt = now - self._levels_at
        if dt <= 0.0:
            return
        self._levels_at = now
        n = self.n_types
        warehouse = 0
        wip = 0
        for i in range(n):
            warehouse += len(self.warehouse[i])
            lin = len(self.input_buffer[i])
            lout = len(self.output_buffer[i])
            self.integral_input[i] += lin * dt
            self.integral_output[i] += lout * dt
            wip += lin + lout + (self.machine_item[i] is not None)
        for load in self.agv_load:
            wip += load != EMPTY
        self.integral_warehouse += warehouse * dt
        self.integral_wip += wip * dt

    def advance_to_now(self) -> None:
        """Bring every time integral and share up to the current time (before reading them)."""
        self._advance_levels()
        now = self.env.now
        for i in range(self.n_types):
            self.machine_time[i][self.machine_state[i]] += now - self._machine_since[i]
            self._machine_since[i] = now
        for k, since in enumerate(self._waiting_since):
            if since >= 0.0:  # a wait still open counts up to now
                self.agv_time[k][AgvActivity.WAITING] += now - since
                self._waiting_since[k] = now
        for k, since in enumerate(self._broken_since):
            if since >= 0.0:  # so does a repair
                self.agv_time[k][BROKEN] += now - since
                self._broken_since[k] = now

    def in_system_integral(self) -> float:
        """The time integral of parts in the system (warehouse and shop) from 0 to now.

        Read without advancing the integrals, so reading it changes no later value.
        """
        level = sum(len(q) for q in self.warehouse) + self.shop_wip()
        return (
            self.integral_warehouse + self.integral_wip + level * (self.env.now - self._levels_at)
        )

    def _mark_warmup(self, warmup_s: float) -> ProcessGenerator:
        yield self.env.timeout(warmup_s)
        self.at_warmup = WindowStart(
            arrived=tuple(self.arrived_by_type),
            offered=tuple(self.offered_by_type),
            started=tuple(self.started_by_type),
            delivered=tuple(self.delivered_by_type),
            in_system_integral=self.in_system_integral(),
        )

    def shop_wip(self) -> int:
        """Parts and assemblies out of the warehouse and not yet delivered."""
        wip = sum(load != EMPTY for load in self.agv_load)
        for i in range(self.n_types):
            wip += len(self.input_buffer[i]) + len(self.output_buffer[i])
            wip += self.machine_item[i] is not None
        return wip

    # ------------------------------------------------------------------ processes

    def _arrival_heading(self, node: int) -> int:
        for a, successors in enumerate(self.layout.successors):
            if node in successors:
                return int(self.layout.edge_heading[(a, node)])
        raise ValueError(f"node {self.layout.node_ids[node]} has no incoming edge")

    def parts_in_system(self) -> dict[str, int]:
        """Where every arrived part is now; the values add up to ``parts_arrived``."""
        return {
            "rejected": self.parts_rejected,
            "warehouse": sum(len(q) for q in self.warehouse),
            "agvs": sum(load != EMPTY for load in self.agv_load),
            "input_buffers": sum(len(q) for q in self.input_buffer),
            "machines": sum(item is not None for item in self.machine_item),
            "output_buffers": sum(len(q) for q in self.output_buffer),
            "delivered": self.assemblies_delivered,
        }

    def check_invariants(self) -> None:
        """Raise ``InvariantError`` if a rule that must always hold is broken."""
        where = self.parts_in_system()
        if sum(where.values()) != self.parts_arrived:
            raise InvariantError(
                f"parts not conserved at t={self.env.now}: arrived {self.parts_arrived}, "
                f"accounted {where}"
            )
        for i in range(self.n_types):
            if not 0 <= self.warehouse_claimed[i] <= len(self.warehouse[i]):
                raise InvariantError(f"warehouse claims of type {i + 1} out of range")
            if len(self.input_buffer[i]) + self.input_reserved[i] > self.input_capacity:
                raise InvariantError(f"D{i + 1} over capacity with its reservations")
            if self.input_reserved[i] < 0:
                raise InvariantError(f"D{i + 1} reservations negative")
            if not 0 <= self.output_claimed[i] <= len(self.output_buffer[i]):
                raise InvariantError(f"P{i + 1} claims out of range")
            if len(self.output_buffer[i]) > self.output_capacity:
                raise InvariantError(f"P{i + 1} over capacity")
        if self.zone_control and max(self._occupancy) > 1:
            raise InvariantError("two AGVs share a location under zone control")
        for i in range(self.n_types):
            # Rule: machines fail only while they assemble, so a broken one holds its part.
            if self.machine_state[i] == MachineState.DOWN and self.machine_item[i] is None:
                raise InvariantError(f"M{i + 1} is down but holds no part")
