"""The simulated plant: warehouse, machines with their buffers, AGVs, as SimPy processes.

The plant knows nothing about who decides: at each decision point it asks its controller
(``Controller`` below). Every public attribute below is state that deciders may read; only the
plant writes it. Lists of plain numbers are used on purpose: the AGV loop runs millions of
times and list indexing is the cheapest access Python has.

Items: a part in the warehouse is its arrival time (a float); once an AGV has loaded it, the
part and later its assembly travel as ``(arrival_time, release_time)``, release being when it
left the warehouse. Both feed the flow-time metrics.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol, runtime_checkable

import numpy as np
import simpy

from fms.actions import EMPTY, IDLE_TASK, Primitive, n_primitive_actions, n_tasks
from fms.control import ControllerError, Level, ProcessGenerator
from fms.layout import Layout
from fms.scenario import Scenario, ScenarioError, check_layout
from fms.streams import (
    RunStreams,
    categorical,
    exponentials,
    standard_normals,
    truncated_normal,
    uniforms,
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


class InvariantError(AssertionError):
    """The plant's state broke a rule that must always hold (a bug, never a user error)."""


_NO_CLAIM = -1
_NO_DIVERSION = -1
_DECIDE_AGAIN = -2
_DIVERSION = "diversion"
"""The cause of the SimPy interrupt that ``Plant.divert`` sends."""
# Plain ints for the hot loops: an enum attribute lookup costs more than a local read.
_LOADED_TRAVEL = int(AgvActivity.LOADED_TRAVEL)
_EMPTY_TRAVEL = int(AgvActivity.EMPTY_TRAVEL)
_LOAD_UNLOAD = int(AgvActivity.LOAD_UNLOAD)
_IDLE_TIME = int(AgvActivity.IDLE)
_FAILED = int(AgvActivity.FAILED)
_BROKEN = int(AgvActivity.BROKEN)
_RIGHT = int(Primitive.RIGHT)
_UNLOAD = int(Primitive.UNLOAD)
_IDLE = int(Primitive.IDLE)
_LOAD = int(Primitive.LOAD)


def _plain_int(answer: Any) -> Any:
    """An int subclass such as ``Primitive.IDLE`` as a plain int; anything else unchanged."""
    if isinstance(answer, int) and not isinstance(answer, bool):
        return int(answer)
    return answer


def _check_truncation(scenario: Scenario) -> None:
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


@runtime_checkable
class Controller(Protocol):
    """What the plant needs from a decider. Dispatchers and learners implement it.

    It sits beside ``Plant`` because each names the other; ``Level`` and
    ``ControllerError`` are in ``fms.control``, below both.
    """

    @property
    def level(self) -> Level:
        """Whether ``decide`` answers with task codes or primitive codes."""
        ...

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run before it starts; ``rng`` is the run's dispatcher stream."""
        ...

    def decide(self, agv: int) -> int | simpy.Event:
        """Choose the next action of AGV ``agv`` (0-based), or return an event that will."""
        ...


class Plant:
    """One run of the plant model.

    Args:
        scenario: the plant's parameters.
        layout: the guide-path layout the scenario names, already loaded.
        controller: the decider of every AGV.
        seed: the run's seed; all randomness comes from ``RunStreams.from_seed(seed)``.
        debug: check the invariants after every simulation event (slow; the tests use it).

    Attributes:
        env: the SimPy environment.
        n_types: number of part types, machines, Di and Pi stations.
        n_agvs: number of AGVs.
        warehouse: per type, arrival times of the parts waiting in the warehouse (FIFO).
        warehouse_claimed: per type, parts an AGV has claimed but not yet loaded.
        input_buffer: per machine, the parts waiting in Di.
        input_reserved: per machine, Di slots reserved by AGVs on their way.
        output_buffer: per machine, the finished assemblies waiting at Pi.
        output_claimed: per machine, assemblies at Pi claimed by an AGV on its way.
        machine_state: per machine, a ``MachineState``.
        agv_location: per AGV, its layout node index.
        agv_heading: per AGV, its compass heading (``fms.layout.Heading``).
        agv_load: per AGV, its load status: 0 empty, i part i, n + i assembly i.
        agv_task: per AGV, the task it is carrying out (task code; -1 before its first).
        agv_action: per AGV, the primitive it is executing now (-1 while deciding).
        request_since: per request id (see ``fms.actions``), when it opened; -1.0 if closed.
        levels_version: a counter that moves whenever a warehouse, buffer, claim or
            reservation changes, so deciders can cache what they derive from them.
        last_reward: per AGV, the reward of its last primitive action.
    """

    def __init__(
        self,
        scenario: Scenario,
        layout: Layout,
        controller: Controller,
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
        _check_truncation(scenario)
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
        self._claim_part = [_NO_CLAIM] * agvs.count
        self._claim_slot = [_NO_CLAIM] * agvs.count
        self._claim_assembly = [_NO_CLAIM] * agvs.count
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
        self._divert_to = [_NO_DIVERSION] * agvs.count
        self._opened: list[int] = []
        self._notify: Any = None
        controller.bind(self, self.streams.dispatcher)
        # Looked up once: a controller without the hook costs one None test per opening.
        self._notify = getattr(controller, "request_opened", None)
        self._task_level = controller.level == Level.TASK
        env = self.env
        env.process(self._arrivals())
        for i in range(n):
            env.process(self._machine(i))
        run_agv = self._task_agv if self._task_level else self._primitive_agv
        self._agv_processes = [env.process(run_agv(k)) for k in range(agvs.count)]
        if scenario.metrics.warmup_s > 0:
            # Started last: it only reads the state, and leaves every other event's order alone.
            env.process(self._mark_warmup(scenario.metrics.warmup_s))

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

    def declare_task(self, agv: int, task: int) -> None:
        """Record that ``agv`` now pursues ``task``, claiming what it serves if still open.

        The task-level router calls this for every task it starts; a primitive-level
        controller may call it so that its Root choices reserve like the rules do. Claims
        the AGV held for an earlier task are released first.
        """
        self._release_claims(agv)
        self.agv_task[agv] = task
        n = self.n_types
        if task == IDLE_TASK or not self.is_open(task):
            return
        self._advance_levels()
        if task <= n:
            i = task - 1
            if self.agv_load[agv] == EMPTY:
                self.warehouse_claimed[i] += 1
                self._claim_part[agv] = i
            self.input_reserved[i] += 1
            self._claim_slot[agv] = i
            self._refresh_material(i)
        else:
            i = task - n - 1
            self.output_claimed[i] += 1
            self._claim_assembly[agv] = i
            self._refresh_assembly(i)

    def _release_claims(self, agv: int) -> None:
        i = self._claim_part[agv]
        if i != _NO_CLAIM:
            self.warehouse_claimed[i] -= 1
            self._claim_part[agv] = _NO_CLAIM
            self._refresh_material(i)
        i = self._claim_slot[agv]
        if i != _NO_CLAIM:
            self.input_reserved[i] -= 1
            self._claim_slot[agv] = _NO_CLAIM
            self._refresh_material(i)
        i = self._claim_assembly[agv]
        if i != _NO_CLAIM:
            self.output_claimed[i] -= 1
            self._claim_assembly[agv] = _NO_CLAIM
            self._refresh_assembly(i)

    def _refresh_material(self, i: int) -> None:
        # Rule: material request i is open iff an unclaimed part i waits in the warehouse
        # and Di has a slot nobody has reserved.
        self.levels_version += 1
        is_open = (
            len(self.warehouse[i]) > self.warehouse_claimed[i]
            and len(self.input_buffer[i]) + self.input_reserved[i] < self.input_capacity
        )
        since = self.request_since
        if is_open:
            if since[i] < 0.0:
                since[i] = self.env.now
                if self._notify is not None:
                    self._queue_notice(i)
        else:
            since[i] = -1.0

    def _refresh_assembly(self, i: int) -> None:
        # Rule: assembly request i is open iff Pi holds an assembly nobody has claimed.
        self.levels_version += 1
        r = self.n_types + i
        since = self.request_since
        if len(self.output_buffer[i]) > self.output_claimed[i]:
            if since[r] < 0.0:
                since[r] = self.env.now
                if self._notify is not None:
                    self._queue_notice(r)
        else:
            since[r] = -1.0

    def _queue_notice(self, request: int) -> None:
        # Rule: the controller hears of an opening after the event that opened it has
        # finished (a zero-delay event), so the plant's state is whole when it acts; the
        # openings of one instant come in the order they happened.
        if not self._opened:
            notice = self.env.event()
            notice.callbacks.append(self._deliver_notices)
            notice.succeed()
        self._opened.append(request)

    def _deliver_notices(self, _event: simpy.Event) -> None:
        opened, self._opened = self._opened, []
        notify = self._notify
        assert notify is not None
        since = self.request_since
        for request in opened:
            if since[request] >= 0.0:  # still open: nobody took it in between
                notify(request)

    # ------------------------------------------------------------------ diversions

    def divertible(self, agv: int) -> bool:
        """Whether ``divert`` may redirect ``agv`` now.

        True for a task-level AGV that is empty and either idling or travelling to the
        pick-up point of its task, not waiting for a location (zone control), broken down,
        deciding, or already diverted.
        """
        if not self._task_level or self._divert_to[agv] != _NO_DIVERSION:
            return False
        if self.agv_load[agv] != EMPTY or self._waiting_since[agv] >= 0.0:
            return False
        if self.agv_broken[agv]:
            return False  # a broken AGV stands until it is repaired
        action = self.agv_action[agv]
        if self.agv_task[agv] == IDLE_TASK:
            return action == _IDLE
        return 0 <= action <= _RIGHT

    def agv_next_node(self, agv: int) -> int:
        """The node ``agv`` is at, or moving to if it is moving: where a diversion starts."""
        loc = self.agv_location[agv]
        if 0 <= self.agv_action[agv] <= _RIGHT and self.agv_task[agv] > IDLE_TASK:
            load = self.agv_load[agv]
            task = self.agv_task[agv]
            if load == EMPTY:
                target = self.request_pickup_node(task - 1)
            elif load <= self.n_types:
                target = self.drop_nodes[load - 1]
            else:
                target = self.unload_node
            if target != loc:
                return self.layout.next_hop[loc][target]
        return loc

    def divert(self, agv: int, task: int | None) -> None:
        """Redirect an idle AGV, or an empty one on its way to a pick-up, to ``task``.

        The AGV's claims are released at once and ``task``'s are made at once (so no other
        AGV takes the request in between); an idle AGV stops idling now, a moving one
        finishes the move under way and starts ``task`` from the node it reaches. With
        ``task`` None it asks its controller again at that node. This is the decision
        interface's way to interrupt an AGV (work-centre-initiated rules, reassignment);
        see ``fms.control``.

        Raises:
            ControllerError: ``agv`` is not ``divertible``, or ``task`` is not idle or a
                task whose request is open.
        """
        if not self.divertible(agv):
            raise ControllerError(
                f"AGV {agv} cannot be diverted at t={self.env.now:.3f}: only an empty "
                "task-level AGV that idles or travels to its pick-up can"
            )
        if task is None:
            self._release_claims(agv)
            self.agv_task[agv] = IDLE_TASK
            self._divert_to[agv] = _DECIDE_AGAIN
        else:
            if not (0 <= task < self.n_task_actions) or (
                task != IDLE_TASK and not self.is_open(task)
            ):
                raise ControllerError(
                    f"AGV {agv} cannot be diverted to task {task} at t={self.env.now:.3f}: "
                    f"its request is not open (open: {[r + 1 for r in self.open_requests()]})"
                )
            self.declare_task(agv, task)
            self._divert_to[agv] = task
        self.diversions += 1
        self._agv_processes[agv].interrupt(_DIVERSION)

    def _take_diversion(self, k: int) -> int:
        """The task a diverted AGV goes on with (-1: ask the controller), clearing it."""
        task = self._divert_to[k]
        self._divert_to[k] = _NO_DIVERSION
        return task if task >= 0 else -1

    # ------------------------------------------------------------------ level integrals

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
                self.agv_time[k][_BROKEN] += now - since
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

    def _arrivals(self) -> ProcessGenerator:
        arrivals = self.scenario.arrivals
        low, high = arrivals.interarrival_bounds
        gaps = uniforms(self.streams.arrivals, low, high)
        types = categorical(self.streams.part_types, arrivals.part_mix)
        timeout = self.env.timeout
        capacity = self.warehouse_capacity
        schedule = arrivals.schedule
        # Changing demand (docs/model.md §3.4): per phase, its start, the factor on the base
        # inter-arrival draw, and the cumulative part mix the type draw is looked up in.
        starts = [0.0] + [phase.from_s for phase in schedule]
        scales = [1.0] + [
            phase.interarrival_mean_s / arrivals.interarrival_mean_s for phase in schedule
        ]
        mixes = [np.cumsum(arrivals.part_mix)] + [
            np.cumsum(phase.part_mix or arrivals.part_mix) for phase in schedule
        ]
        for mix in mixes:
            mix[-1] = 1.0  # guard the last bin against rounding, as categorical does
        unit = uniforms(self.streams.part_types, 0.0, 1.0) if schedule else None
        phase = 0
        last = len(starts) - 1
        while True:
            if unit is None:
                yield timeout(next(gaps))
                i = next(types)
            else:
                while phase < last and starts[phase + 1] <= self.env.now:
                    phase += 1
                yield timeout(next(gaps) * scales[phase])
                while phase < last and starts[phase + 1] <= self.env.now:
                    phase += 1
                i = int(np.searchsorted(mixes[phase], next(unit), side="right"))
            self.parts_arrived += 1
            self.offered_by_type[i] += 1
            queue = self.warehouse[i]
            if len(queue) >= capacity:
                self.parts_rejected += 1
                continue
            self._advance_levels()
            queue.append(self.env.now)
            self.arrived_by_type[i] += 1
            total = sum(len(q) for q in self.warehouse)
            if total > self.max_warehouse:
                self.max_warehouse = total
            self._refresh_material(i)

    def _set_machine_state(self, i: int, state: MachineState) -> None:
        now = self.env.now
        self.machine_time[i][self.machine_state[i]] += now - self._machine_since[i]
        self._machine_since[i] = now
        self.machine_state[i] = state

    def _machine(self, i: int) -> ProcessGenerator:
        machines = self.scenario.machines
        durations = truncated_normal(
            standard_normals(self.streams.assembly[i]),
            machines.assembly_mean_s[i],
            machines.assembly_sd_s,
            self.scenario.agvs.min_duration_s,
        )
        env = self.env
        inputs = self.input_buffer[i]
        outputs = self.output_buffer[i]
        breakdowns = self.scenario.breakdowns
        failing = breakdowns.machines_fail
        draws = exponentials(self.streams.machine_failures[i])
        mtbf, repair = breakdowns.machine_mtbf_s, breakdowns.machine_repair_mean_s
        to_failure = mtbf * next(draws) if failing else 0.0
        while True:
            if not inputs:
                self._set_machine_state(i, MachineState.STARVED)
                wake = self._machine_wake[i] = env.event()
                yield wake
            self._advance_levels()
            self.machine_item[i] = inputs.popleft()
            self.started_by_type[i] += 1
            self._refresh_material(i)
            self._set_machine_state(i, MachineState.BUSY)
            remaining = next(durations)
            if failing:
                # Rule: a machine wears only while it assembles; a failure pauses the
                # assembly, which resumes where it stopped once repaired. The part stays in
                # the machine (machine_item) throughout.
                while to_failure <= remaining:
                    yield env.timeout(to_failure)
                    remaining -= to_failure
                    self.machine_failures[i] += 1
                    self._set_machine_state(i, MachineState.DOWN)
                    yield env.timeout(repair * next(draws))
                    self._set_machine_state(i, MachineState.BUSY)
                    to_failure = mtbf * next(draws)
                to_failure -= remaining
            yield env.timeout(remaining)
            if len(outputs) >= self.output_capacity:
                # Rule: a machine whose Pi is full holds its assembly and is blocked.
                self._set_machine_state(i, MachineState.BLOCKED)
                wake = self._machine_wake[i] = env.event()
                yield wake
            self._advance_levels()
            item = self.machine_item[i]
            assert item is not None
            outputs.append(item)
            self.machine_item[i] = None
            if len(outputs) > self.max_output[i]:
                self.max_output[i] = len(outputs)
            self._refresh_assembly(i)

    def _wake_machine(self, i: int, waiting_in: MachineState) -> None:
        """Wake machine ``i`` if it waits in state ``waiting_in`` (starved or blocked)."""
        wake = self._machine_wake[i]
        if wake is not None and self.machine_state[i] == waiting_in:
            self._machine_wake[i] = None
            wake.succeed()

    def _arrival_heading(self, node: int) -> int:
        for a, successors in enumerate(self.layout.successors):
            if node in successors:
                return int(self.layout.edge_heading[(a, node)])
        raise ValueError(f"node {self.layout.node_ids[node]} has no incoming edge")

    # ------------------------------------------------------------------ item effects

    def _try_load(self, k: int, i: int) -> bool:
        """AGV ``k`` at its location loads an item of type index ``i``; False if illegal."""
        if self.agv_load[k] != EMPTY:
            return False
        loc = self.agv_location[k]
        now = self.env.now
        if loc == self.load_node:
            queue = self.warehouse[i]
            if self._claim_part[k] == i:
                self.warehouse_claimed[i] -= 1
                self._claim_part[k] = _NO_CLAIM
            elif len(queue) <= self.warehouse_claimed[i]:
                return False
            self._advance_levels()
            self.agv_item[k] = (queue.popleft(), now)
            self.agv_load[k] = i + 1
            self._refresh_material(i)
            return True
        if self._pick_at[loc] == i:
            queue2 = self.output_buffer[i]
            if self._claim_assembly[k] == i:
                self.output_claimed[i] -= 1
                self._claim_assembly[k] = _NO_CLAIM
            elif len(queue2) <= self.output_claimed[i]:
                return False
            self._advance_levels()
            self.agv_item[k] = queue2.popleft()
            self.agv_load[k] = self.n_types + i + 1
            self._refresh_assembly(i)
            self._wake_machine(i, MachineState.BLOCKED)
            return True
        return False

    def _try_unload(self, k: int) -> bool:
        """AGV ``k`` puts its load down where it is; False if illegal."""
        load = self.agv_load[k]
        if load == EMPTY:
            return False
        loc = self.agv_location[k]
        n = self.n_types
        item = self.agv_item[k]
        assert item is not None
        if load <= n:
            i = load - 1
            if self._drop_at[loc] != i:
                return False
            buffer = self.input_buffer[i]
            if self._claim_slot[k] == i:
                self.input_reserved[i] -= 1
                self._claim_slot[k] = _NO_CLAIM
            elif len(buffer) + self.input_reserved[i] >= self.input_capacity:
                return False
            self._advance_levels()
            buffer.append(item)
            if len(buffer) > self.max_input[i]:
                self.max_input[i] = len(buffer)
            self.agv_load[k] = EMPTY
            self.agv_item[k] = None
            self._refresh_material(i)
            self._wake_machine(i, MachineState.STARVED)
            return True
        if loc != self.unload_node:
            return False
        self._advance_levels()
        now = self.env.now
        self.agv_load[k] = EMPTY
        self.agv_item[k] = None
        self.assemblies_delivered += 1
        self.delivered_by_type[load - n - 1] += 1
        self.delivery_times.append(now)
        self.flow_times.append(now - item[0])
        self.shop_times.append(now - item[1])
        return True

    # ------------------------------------------------------------------ AGV processes

    def _durations(
        self, k: int
    ) -> tuple[Iterator[float], float, float, float, float, float, float]:
        agvs = self.scenario.agvs
        return (
            standard_normals(self.streams.action_times[k]),
            agvs.primitive_mean_s,
            agvs.load_unload_mean_s,
            agvs.primitive_sd_s,
            agvs.idle_mean_s,
            agvs.idle_sd_s,
            agvs.min_duration_s,
        )

    def _bad_answer(self, k: int, answer: object, limit: int) -> ControllerError:
        return ControllerError(
            f"controller {type(self.controller).__name__} answered {answer!r} for AGV {k}; "
            f"a {self.controller.level.value}-level action is an int in 0..{limit - 1}"
        )

    def _wait_for_room(self, k: int, node: int) -> ProcessGenerator:
        """Zone control: wait until ``node`` is free, counting the time as waiting."""
        self._waiting_since[k] = self.env.now
        self._awaiting[node] += 1
        while self._occupancy[node]:
            vacated = self._vacated[node]
            if vacated is None:
                vacated = self._vacated[node] = self.env.event()
            yield vacated
        self._awaiting[node] -= 1
        self.agv_time[k][AgvActivity.WAITING] += self.env.now - self._waiting_since[k]
        self._waiting_since[k] = -1.0

    def awaited(self, node: int) -> bool:
        """Whether an AGV waits to enter ``node`` now (zone control; always False when off).

        What a decider may observe about congestion: an AGV standing on an awaited node
        holds up the one waiting, so it can choose to make way (docs/model.md §4.5).
        """
        return self._awaiting[node] > 0

    def occupied(self, node: int) -> bool:
        """Whether an AGV stands on ``node`` or is moving onto it (zone control; else False)."""
        return self.zone_control and self._occupancy[node] > 0

    def _agv_breakdown(self, k: int, repair_s: float) -> ProcessGenerator:
        """AGV ``k`` stands where it is, load and claims kept, for ``repair_s`` seconds."""
        self.agv_failures[k] += 1
        self.agv_broken[k] = True
        self._broken_since[k] = self.env.now
        yield self.env.timeout(repair_s)
        self.agv_time[k][_BROKEN] += self.env.now - self._broken_since[k]
        self._broken_since[k] = -1.0
        self.agv_broken[k] = False

    def _agv_wear(self, k: int) -> tuple[bool, Iterator[float], float, float]:
        """Whether AGV ``k`` fails, its failure draws, mean time between failures, repair."""
        breakdowns = self.scenario.breakdowns
        return (
            breakdowns.agvs_fail,
            exponentials(self.streams.agv_failures[k]),
            breakdowns.agv_mtbf_s,
            breakdowns.agv_repair_mean_s,
        )

    def _leave(self, node: int) -> None:
        self._occupancy[node] -= 1
        vacated = self._vacated[node]
        if vacated is not None and not self._occupancy[node]:
            self._vacated[node] = None
            vacated.succeed()

    def _task_agv(self, k: int) -> ProcessGenerator:
        """An AGV driven by task codes; the router turns each task into primitives."""
        env = self.env
        timeout = env.timeout
        decide = self.controller.decide
        normals, pm, hm, ps, im, isd, floor = self._durations(k)
        failing, wear_draws, mtbf, repair = self._agv_wear(k)
        wear = mtbf * next(wear_draws) if failing else 0.0
        timed = self.travel_timed
        hop_mean = self._hop_mean
        next_hop = self.layout.next_hop
        hop_heading = self._hop_heading
        location = self.agv_location
        heading = self.agv_heading
        action = self.agv_action
        node_time = self.agv_node_time
        times = self.agv_time[k]
        zone = self.zone_control
        n = self.n_types
        limit = self.n_task_actions
        r_success, r_failure, r_step = self._r_success, self._r_failure, self._r_step
        empty_travel, idle, unload, load = _EMPTY_TRAVEL, _IDLE, _UNLOAD, _LOAD
        load_node, unload_node = self.load_node, self.unload_node
        forced = -1  # a task given by Plant.divert, already declared
        while True:
            action[k] = -1
            if forced < 0:
                task = decide(k)
                if task.__class__ is not int:
                    if isinstance(task, simpy.Event):
                        task = yield task  # a deferred decision
                    task = _plain_int(task)
                if not (task.__class__ is int and 0 <= task < limit):
                    raise self._bad_answer(k, task, limit)
                self.decisions[k] += 1
                self.declare_task(k, task)
            else:
                task, forced = forced, -1
            if task == IDLE_TASK:
                while True:
                    d = im + isd * next(normals)
                    if d >= floor:
                        break
                action[k] = idle
                started = env.now
                try:
                    yield timeout(d)
                except simpy.Interrupt:
                    # Plant.divert: the idle ends now.
                    d = env.now - started
                    forced = self._take_diversion(k)
                times[_IDLE_TIME] += d
                node_time[location[k]] += d
                self.primitive_actions[k] += 1
                self.reward_total[k] += r_step
                continue
            # A task is two legs: go to the pick-up point and load, go to the drop point and
            # unload. A leg is skipped when the AGV already carries the task's item.
            if task <= n:
                i = task - 1
                legs = ((load_node, i), (self.drop_nodes[i], -1))
                skip_first = self.agv_load[k] == task
            else:
                i = task - n - 1
                legs = ((self.pick_nodes[i], i), (unload_node, -1))
                skip_first = self.agv_load[k] == task
            diverted = False
            for leg, (dst, load_type) in enumerate(legs):
                if leg == 0 and skip_first:
                    continue
                # --- travel: the hot loop ---
                loc = location[k]
                moves = 0
                spent = 0.0
                while loc != dst:
                    nxt = next_hop[loc][dst]
                    new_heading = hop_heading[loc][dst]
                    if zone:
                        if self._occupancy[nxt]:
                            yield from self._wait_for_room(k, nxt)
                        self._occupancy[nxt] += 1
                    mean = hop_mean[loc][dst] if timed else pm
                    while True:
                        d = mean + ps * next(normals)
                        if d >= floor:
                            break
                    # LEFT/FORWARD/RIGHT are 0/1/2: the heading change -1/0/+1, plus one.
                    action[k] = (new_heading - heading[k] + 1) & 3
                    move = timeout(d)
                    try:
                        yield move
                    except simpy.Interrupt:
                        # Plant.divert: the move under way ends at the next node, where the
                        # new task starts. (A try block costs nothing until it catches.)
                        yield move
                        diverted = True
                    if zone:
                        self._leave(loc)
                    node_time[loc] += d
                    loc = location[k] = nxt
                    heading[k] = new_heading
                    moves += 1
                    spent += d
                    if failing:
                        # Rule: an AGV wears while it works; it fails between two actions.
                        wear -= d
                        if wear <= 0.0:
                            yield from self._agv_breakdown(k, repair * next(wear_draws))
                            wear = mtbf * next(wear_draws)
                    if diverted:
                        break
                if moves:
                    loaded = self.agv_load[k] != EMPTY
                    times[empty_travel - loaded] += spent
                    self.primitive_actions[k] += moves
                    self.reward_total[k] += r_step * moves
                if diverted:
                    break
                # --- load or unload ---
                while True:
                    d = hm + ps * next(normals)
                    if d >= floor:
                        break
                action[k] = unload if load_type < 0 else load + load_type
                yield timeout(d)
                node_time[loc] += d
                self.primitive_actions[k] += 1
                done = self._try_unload(k) if load_type < 0 else self._try_load(k, load_type)
                if done:
                    times[_LOAD_UNLOAD] += d
                    self.reward_total[k] += r_success
                else:
                    times[_FAILED] += d
                    self.failed_actions[k] += 1
                    self.reward_total[k] += r_failure
                if failing:
                    wear -= d
                    if wear <= 0.0:
                        yield from self._agv_breakdown(k, repair * next(wear_draws))
                        wear = mtbf * next(wear_draws)
                if not done:
                    break
            if diverted:
                forced = self._take_diversion(k)  # its claims are the new task's
                continue
            self._release_claims(k)

    def _primitive_agv(self, k: int) -> ProcessGenerator:
        """An AGV driven one primitive action at a time."""
        env = self.env
        timeout = env.timeout
        decide = self.controller.decide
        normals, pm, hm, ps, im, isd, floor = self._durations(k)
        failing, wear_draws, mtbf, repair = self._agv_wear(k)
        wear = mtbf * next(wear_draws) if failing else 0.0
        timed = self.travel_timed
        move_mean = self._move_mean
        branch = self.layout.branch
        location = self.agv_location
        heading = self.agv_heading
        action = self.agv_action
        node_time = self.agv_node_time
        times = self.agv_time[k]
        zone = self.zone_control
        limit = self.n_actions
        last_reward = self.last_reward
        decisions, primitive_actions = self.decisions, self.primitive_actions
        reward_total, agv_load = self.reward_total, self.agv_load
        r_success, r_failure, r_step = self._r_success, self._r_failure, self._r_step
        empty_travel, idle, unload, load, right = _EMPTY_TRAVEL, _IDLE, _UNLOAD, _LOAD, _RIGHT
        while True:
            action[k] = -1
            a = decide(k)
            if a.__class__ is not int:
                if isinstance(a, simpy.Event):
                    a = yield a  # a deferred decision
                a = _plain_int(a)
            if not (a.__class__ is int and 0 <= a < limit):
                raise self._bad_answer(k, a, limit)
            decisions[k] += 1
            loc = location[k]
            if a == idle:
                mean, sd = im, isd
            elif a <= right:
                mean, sd = (move_mean[loc][heading[k]][a] if timed else pm), ps
            else:
                mean, sd = hm, ps
            while True:
                d = mean + sd * next(normals)
                if d >= floor:
                    break
            action[k] = a
            if a <= right:
                nxt = branch[loc][heading[k]][a]
                if nxt < 0:
                    yield timeout(d)
                    times[_FAILED] += d
                    self.failed_actions[k] += 1
                    reward = r_step
                else:
                    if zone:
                        if self._occupancy[nxt]:
                            yield from self._wait_for_room(k, nxt)
                        self._occupancy[nxt] += 1
                    yield timeout(d)
                    if zone:
                        self._leave(loc)
                    times[empty_travel - (agv_load[k] != 0)] += d
                    location[k] = nxt
                    heading[k] = (heading[k] + a - 1) & 3
                    reward = r_step
            elif a == idle:
                yield timeout(d)
                times[_IDLE_TIME] += d
                reward = r_step
            else:
                yield timeout(d)
                done = self._try_unload(k) if a == unload else self._try_load(k, a - load)
                if done:
                    times[_LOAD_UNLOAD] += d
                    reward = r_success
                else:
                    times[_FAILED] += d
                    self.failed_actions[k] += 1
                    reward = r_failure
            node_time[loc] += d
            primitive_actions[k] += 1
            reward_total[k] += reward
            last_reward[k] = reward
            if failing and a != idle:
                wear -= d
                if wear <= 0.0:
                    yield from self._agv_breakdown(k, repair * next(wear_draws))
                    wear = mtbf * next(wear_draws)

    # ------------------------------------------------------------------ running

    def run(self, until: float, observer: Callable[[], None] | None = None) -> None:
        """Advance the simulation to time ``until`` (seconds), events at ``until`` included.

        Args:
            until: simulated time to run to.
            observer: called after every event (``fms.trace.TraceRecorder.observe``). With
                none, SimPy's own loop runs the events: no per-event hook, no cost.
        """
        # Rule: a run covers [0, until]. SimPy's run(until) stops before the events at exactly
        # ``until``, which would drop the last throughput window whenever the horizon is a
        # multiple of the window, so those are stepped here.
        env = self.env
        if observer is not None:
            self._run_observed(until, observer)
            return
        if not self.debug:
            if env.now < until:
                env.run(until=until)
            while env.peek() <= until:
                env.step()
            return
        while env.peek() <= until:
            env.step()
            self.check_invariants()
        if env.now < until:
            env.run(until=until)
        self.check_invariants()

    def _run_observed(self, until: float, observer: Callable[[], None]) -> None:
        # The same events in the same order as run(): stepping one at a time changes no
        # result, only who gets control between events.
        env = self.env
        step, peek = env.step, env.peek
        check = self.check_invariants if self.debug else None
        while peek() <= until:
            step()
            observer()
            if check is not None:
                check()
        if env.now < until:
            env.run(until=until)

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
