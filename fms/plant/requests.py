"""Requests, claims and diversions: who serves what, and the notices deciders get.

A request opens when a warehouse queue or a Pi holds an item no AGV has claimed (docs/model.md
section 5); an AGV that declares a task claims what it serves, so that two AGVs never serve
the same item; a task-level controller may divert an AGV travelling empty to another task
(``fms.control``), and hears of each request that opens (``request_opened``).
"""

from __future__ import annotations

import simpy

from fms.actions import EMPTY, IDLE_TASK
from fms.control import ControllerError
from fms.plant.state import (
    DECIDE_AGAIN,
    DIVERSION,
    IDLE,
    NO_CLAIM,
    NO_DIVERSION,
    RIGHT,
    PlantState,
)


class Requests(PlantState):
    """The plant's requests and claims (a part of ``fms.plant.model.Plant``)."""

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
        if i != NO_CLAIM:
            self.warehouse_claimed[i] -= 1
            self._claim_part[agv] = NO_CLAIM
            self._refresh_material(i)
        i = self._claim_slot[agv]
        if i != NO_CLAIM:
            self.input_reserved[i] -= 1
            self._claim_slot[agv] = NO_CLAIM
            self._refresh_material(i)
        i = self._claim_assembly[agv]
        if i != NO_CLAIM:
            self.output_claimed[i] -= 1
            self._claim_assembly[agv] = NO_CLAIM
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
        if not self._task_level or self._divert_to[agv] != NO_DIVERSION:
            return False
        if self.agv_load[agv] != EMPTY or self._waiting_since[agv] >= 0.0:
            return False
        if self.agv_broken[agv]:
            return False  # a broken AGV stands until it is repaired
        action = self.agv_action[agv]
        if self.agv_task[agv] == IDLE_TASK:
            return action == IDLE
        return 0 <= action <= RIGHT

    def agv_waiting(self, agv: int) -> bool:
        """Whether ``agv`` waits for a location to free (zone control) now."""
        return self._waiting_since[agv] >= 0.0

    def agv_next_node(self, agv: int) -> int:
        """The node ``agv`` is at, or moving to if it is moving: where a diversion starts."""
        loc = self.agv_location[agv]
        if 0 <= self.agv_action[agv] <= RIGHT and self.agv_task[agv] > IDLE_TASK:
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
        held = self.held_diversions
        if held is not None:
            held.append((agv, task))
            return
        if not self.divertible(agv):
            raise ControllerError(
                f"AGV {agv} cannot be diverted at t={self.env.now:.3f}: only an empty "
                "task-level AGV that idles or travels to its pick-up can"
            )
        if task is None:
            self._release_claims(agv)
            self.agv_task[agv] = IDLE_TASK
            self._divert_to[agv] = DECIDE_AGAIN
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
        self._agv_processes[agv].interrupt(DIVERSION)

    def _take_diversion(self, k: int) -> int:
        """The task a diverted AGV goes on with (-1: ask the controller), clearing it."""
        task = self._divert_to[k]
        self._divert_to[k] = NO_DIVERSION
        return task if task >= 0 else -1

    # ------------------------------------------------------------------ level integrals
