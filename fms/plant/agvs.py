"""The AGVs as SimPy processes: each asks its controller at every decision point and
carries out the answer, a task (task level) or a primitive move, load, unload or idle
(primitive level); loads and unloads, zone control and AGV breakdowns (docs/model.md
sections 4 and 5)."""

from __future__ import annotations

import simpy

from fms.actions import EMPTY, IDLE_TASK
from fms.control import ControllerError, ProcessGenerator
from fms.plant.draws import Draws, exponential_draws, normal_draws
from fms.plant.machines import Machines
from fms.plant.state import (
    BROKEN,
    EMPTY_TRAVEL,
    FAILED,
    IDLE,
    IDLE_TIME,
    LOAD,
    LOAD_UNLOAD,
    NO_CLAIM,
    RIGHT,
    UNLOAD,
    AgvActivity,
    MachineState,
    plain_int,
)


class Vehicles(Machines):
    """The plant's AGV processes (a part of ``fms.plant.model.Plant``)."""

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
                self._claim_part[k] = NO_CLAIM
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
                self._claim_assembly[k] = NO_CLAIM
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
                self._claim_slot[k] = NO_CLAIM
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
    ) -> tuple[Draws, float, float, float, float, float, float]:
        agvs = self.scenario.agvs
        return (
            normal_draws(self.streams.action_times[k]),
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
        self.agv_time[k][BROKEN] += self.env.now - self._broken_since[k]
        self._broken_since[k] = -1.0
        self.agv_broken[k] = False

    def _agv_wear(self, k: int) -> tuple[bool, Draws, float, float]:
        """Whether AGV ``k`` fails, its failure draws, mean time between failures, repair."""
        breakdowns = self.scenario.breakdowns
        return (
            breakdowns.agvs_fail,
            exponential_draws(self.streams.agv_failures[k]),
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
        wear = mtbf * wear_draws.take() if failing else 0.0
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
        empty_travel, idle, unload, load = EMPTY_TRAVEL, IDLE, UNLOAD, LOAD
        load_node, unload_node = self.load_node, self.unload_node
        forced = -1  # a task given by Plant.divert, already declared
        while True:
            action[k] = -1
            if forced < 0:
                task = decide(k)
                if task.__class__ is not int:
                    if isinstance(task, simpy.Event):
                        task = yield task  # a deferred decision
                    if task.__class__ is not int:
                        task = plain_int(task)
                if not (task.__class__ is int and 0 <= task < limit):
                    raise self._bad_answer(k, task, limit)
                self.decisions[k] += 1
                self.declare_task(k, task)
            else:
                task, forced = forced, -1
            if task == IDLE_TASK:
                while True:
                    d = im + isd * normals.take()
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
                times[IDLE_TIME] += d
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
                        d = mean + ps * normals.take()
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
                            yield from self._agv_breakdown(k, repair * wear_draws.take())
                            wear = mtbf * wear_draws.take()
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
                    d = hm + ps * normals.take()
                    if d >= floor:
                        break
                action[k] = unload if load_type < 0 else load + load_type
                yield timeout(d)
                node_time[loc] += d
                self.primitive_actions[k] += 1
                done = self._try_unload(k) if load_type < 0 else self._try_load(k, load_type)
                if done:
                    times[LOAD_UNLOAD] += d
                    self.reward_total[k] += r_success
                else:
                    times[FAILED] += d
                    self.failed_actions[k] += 1
                    self.reward_total[k] += r_failure
                if failing:
                    wear -= d
                    if wear <= 0.0:
                        yield from self._agv_breakdown(k, repair * wear_draws.take())
                        wear = mtbf * wear_draws.take()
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
        wear = mtbf * wear_draws.take() if failing else 0.0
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
        empty_travel, idle, unload, load, right = EMPTY_TRAVEL, IDLE, UNLOAD, LOAD, RIGHT
        while True:
            action[k] = -1
            a = decide(k)
            if a.__class__ is not int:
                if isinstance(a, simpy.Event):
                    a = yield a  # a deferred decision
                if a.__class__ is not int:
                    a = plain_int(a)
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
                d = mean + sd * normals.take()
                if d >= floor:
                    break
            action[k] = a
            if a <= right:
                nxt = branch[loc][heading[k]][a]
                if nxt < 0:
                    yield timeout(d)
                    times[FAILED] += d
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
                times[IDLE_TIME] += d
                reward = r_step
            else:
                yield timeout(d)
                done = self._try_unload(k) if a == unload else self._try_load(k, a - load)
                if done:
                    times[LOAD_UNLOAD] += d
                    reward = r_success
                else:
                    times[FAILED] += d
                    self.failed_actions[k] += 1
                    reward = r_failure
            node_time[loc] += d
            primitive_actions[k] += 1
            reward_total[k] += reward
            last_reward[k] = reward
            if failing and a != idle:
                wear -= d
                if wear <= 0.0:
                    yield from self._agv_breakdown(k, repair * wear_draws.take())
                    wear = mtbf * wear_draws.take()
