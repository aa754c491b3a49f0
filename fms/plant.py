"""The simulated plant: warehouse, machines with their buffers, AGVs, as SimPy processes.

The plant knows nothing about who decides: at each decision point it asks its controller
(``fms.control``). Every public attribute below is state that deciders may read; only the
plant writes it. Lists of plain numbers are used on purpose: the AGV loop runs millions of
times and list indexing is the cheapest access Python has.

Items: a part in the warehouse is its arrival time (a float); once an AGV has loaded it, the
part and later its assembly travel as ``(arrival_time, release_time)``, release being when it
left the warehouse. Both feed the flow-time metrics.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator
from enum import IntEnum
from typing import Any

import simpy

from fms.actions import EMPTY, IDLE_TASK, Primitive, n_primitive_actions, n_tasks
from fms.control import Controller, ControllerError, Level, ProcessGenerator
from fms.layout import Layout
from fms.scenario import Scenario, ScenarioError
from fms.streams import RunStreams, categorical, standard_normals, truncated_normal, uniforms

Item = tuple[float, float]
"""A part or assembly on its way through the shop: (arrival time, release time)."""


class MachineState(IntEnum):
    """What a machine is doing."""

    STARVED = 0
    BUSY = 1
    BLOCKED = 2


class AgvActivity(IntEnum):
    """Where an AGV's time goes (the time-share metrics)."""

    LOADED_TRAVEL = 0
    EMPTY_TRAVEL = 1
    LOAD_UNLOAD = 2
    IDLE = 3
    FAILED = 4
    WAITING = 5


class InvariantError(AssertionError):
    """The plant's state broke a rule that must always hold (a bug, never a user error)."""


_NO_CLAIM = -1
# Plain ints for the hot loops: an enum attribute lookup costs more than a local read.
_LOADED_TRAVEL = int(AgvActivity.LOADED_TRAVEL)
_EMPTY_TRAVEL = int(AgvActivity.EMPTY_TRAVEL)
_LOAD_UNLOAD = int(AgvActivity.LOAD_UNLOAD)
_IDLE_TIME = int(AgvActivity.IDLE)
_FAILED = int(AgvActivity.FAILED)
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
        if layout.n_types != n:
            raise ValueError(
                f"scenario {scenario.name!r} has {n} part types but layout "
                f"{layout.source} has stations for {layout.n_types}"
            )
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

        reward = scenario.reward
        self._r_success = reward.success
        self._r_failure = reward.failure
        self._r_step = reward.step
        self.n_actions = n_primitive_actions(n)
        self.n_task_actions = n_tasks(n)

        controller.bind(self, self.streams.dispatcher)
        env = self.env
        env.process(self._arrivals())
        for i in range(n):
            env.process(self._machine(i))
        run_agv = self._task_agv if controller.level == Level.TASK else self._primitive_agv
        for k in range(agvs.count):
            env.process(run_agv(k))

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
        else:
            since[r] = -1.0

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
        while True:
            yield timeout(next(gaps))
            i = next(types)
            self.parts_arrived += 1
            queue = self.warehouse[i]
            if len(queue) >= capacity:
                self.parts_rejected += 1
                continue
            self._advance_levels()
            queue.append(self.env.now)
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
        while True:
            if not inputs:
                self._set_machine_state(i, MachineState.STARVED)
                wake = self._machine_wake[i] = env.event()
                yield wake
            self._advance_levels()
            self.machine_item[i] = inputs.popleft()
            self._refresh_material(i)
            self._set_machine_state(i, MachineState.BUSY)
            yield env.timeout(next(durations))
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
        self.delivery_times.append(now)
        self.flow_times.append(now - item[0])
        self.shop_times.append(now - item[1])
        return True

    # ------------------------------------------------------------------ AGV processes

    def _durations(self, k: int) -> tuple[Iterator[float], float, float, float, float, float]:
        agvs = self.scenario.agvs
        return (
            standard_normals(self.streams.action_times[k]),
            agvs.primitive_mean_s,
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
        while self._occupancy[node]:
            vacated = self._vacated[node]
            if vacated is None:
                vacated = self._vacated[node] = self.env.event()
            yield vacated
        self.agv_time[k][AgvActivity.WAITING] += self.env.now - self._waiting_since[k]
        self._waiting_since[k] = -1.0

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
        normals, pm, ps, im, isd, floor = self._durations(k)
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
        while True:
            action[k] = -1
            task = decide(k)
            if task.__class__ is not int:
                if isinstance(task, simpy.Event):
                    task = yield task  # a deferred decision
                task = _plain_int(task)
            if not (task.__class__ is int and 0 <= task < limit):
                raise self._bad_answer(k, task, limit)
            self.decisions[k] += 1
            self.declare_task(k, task)
            if task == IDLE_TASK:
                while True:
                    d = im + isd * next(normals)
                    if d >= floor:
                        break
                action[k] = idle
                yield timeout(d)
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
                    while True:
                        d = pm + ps * next(normals)
                        if d >= floor:
                            break
                    # LEFT/FORWARD/RIGHT are 0/1/2: the heading change -1/0/+1, plus one.
                    action[k] = (new_heading - heading[k] + 1) & 3
                    yield timeout(d)
                    if zone:
                        self._leave(loc)
                    node_time[loc] += d
                    loc = location[k] = nxt
                    heading[k] = new_heading
                    moves += 1
                    spent += d
                if moves:
                    loaded = self.agv_load[k] != EMPTY
                    times[empty_travel - loaded] += spent
                    self.primitive_actions[k] += moves
                    self.reward_total[k] += r_step * moves
                # --- load or unload ---
                while True:
                    d = pm + ps * next(normals)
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
                    break
            self._release_claims(k)

    def _primitive_agv(self, k: int) -> ProcessGenerator:
        """An AGV driven one primitive action at a time."""
        env = self.env
        timeout = env.timeout
        decide = self.controller.decide
        normals, pm, ps, im, isd, floor = self._durations(k)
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
            else:
                mean, sd = pm, ps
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
