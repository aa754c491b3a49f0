"""The dispatcher protocol and the base class of the vehicle-initiated rules."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from fms.actions import EMPTY, IDLE_TASK
from fms.control import Level
from fms.plant import Controller, Plant

REQUEST_AGES = ("oldest-part", "claim")
"""The readings of a request's age a ``TaskRule`` takes (``request_age``; docs/model.md
section 6)."""


@runtime_checkable
class Dispatcher(Controller, Protocol):
    """A decider the benchmark can run: a ``fms.plant.Controller``.

    ``bind(plant, rng)`` is called once per run before it starts, ``decide(agv)`` at every
    decision point of every AGV, answering with one action of ``level``: task codes for
    ``Level.TASK`` (the plant's router drives), primitive codes for ``Level.PRIMITIVE``.
    A dispatcher must draw all its randomness from the ``rng`` it is bound with, so that a run
    is reproducible from its seed.
    """


class TaskRule:
    """Base of the vehicle-initiated dispatching rules (Egbelu & Tanchoco, 1984).

    A vehicle that has become free picks one open request (``fms.actions``: a material
    request per type, an assembly request per Pi); with none open it idles once and decides
    again. The plant reserves what the chosen request serves, so no two AGVs serve the same
    request. Subclasses define ``choose``; ties are broken by the oldest request, then the
    lowest request id, so every rule is deterministic.
    """

    level = Level.TASK

    def __init__(self, *, check_room: bool = True, request_age: str = "oldest-part") -> None:
        """Build the rule.

        Args:
            check_room: True (the default): a material request is open only while Di has an
                unreserved slot (docs/model.md section 5.1). False: a part is sent as soon as
                it waits in the warehouse, whatever Di holds, and a vehicle with a part for a
                full Di waits there, one idle action at a time, until a slot frees (the
                behaviour of Egbelu and Tanchoco's finite-queue study; docs/model.md
                section 6). Both see the same requests' times in ``request_times``.
            request_age: when a request's time starts, one of ``REQUEST_AGES``
                (docs/model.md section 6): ``"oldest-part"`` (the default) dates a request
                from the start of what it has waited for longest, the plant's opening time
                (``request_since``), or with ``check_room`` off the arrival of the oldest
                part it would carry, so a type whose parts queue stays the oldest;
                ``"claim"`` restarts a request's time whenever this rule gives it to a
                vehicle and it stays open (modified FCFS's one saved call per work centre,
                stamped anew when it is met), so the types are served in turn.

        Raises:
            ValueError: ``check_room`` is not a bool or ``request_age`` not one of
                ``REQUEST_AGES``.
        """
        if not isinstance(check_room, bool):
            raise ValueError(f"check_room must be true or false (got {check_room!r})")
        if not isinstance(request_age, str) or request_age not in REQUEST_AGES:
            allowed = ", ".join(repr(a) for a in REQUEST_AGES)
            raise ValueError(f"request_age must be one of {allowed} (got {request_age!r})")
        self.plant: Plant | None = None
        self.rng: np.random.Generator | None = None
        self.check_room = check_room
        self.request_age = request_age
        self.request_times: Sequence[float] = ()
        """Per request id, when it opened (-1.0: closed), for ``choose``: the plant's
        ``request_since``, or with ``check_room`` off the arrival of the part it would carry;
        with ``request_age = "claim"`` the later of that and the request's last claim."""
        self._claimed_at: list[float] = []

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run."""
        self.plant = plant
        self.rng = rng
        self._claimed_at = [-1.0] * (2 * plant.n_types)

    def decide(self, agv: int) -> int:
        """The task serving the chosen open request, or idle if none is open."""
        plant = self.plant
        assert plant is not None, "bind() first"
        if self.check_room:
            since = self.request_times = plant.request_since
        else:
            load = plant.agv_load[agv]
            if load != EMPTY:
                return self._wait_to_put(plant, load)
            since = self.request_times = self._unchecked_times(plant, agv)
        if self.request_age == "claim":
            since = self.request_times = self._restamped(since)
        requests = [r for r in range(len(since)) if since[r] >= 0.0]
        if not requests:
            return IDLE_TASK
        chosen = self.choose(plant, agv, requests)
        if self.request_age == "claim":
            self._claimed_at[chosen] = plant.now
        return chosen + 1

    def _restamped(self, since: Sequence[float]) -> list[float]:
        # Rule: an open request dates from its own time or its last claim, whichever is later
        # (a claim at the instant it opened changes nothing); a closed one stays closed.
        claimed = self._claimed_at
        return [s if s < 0.0 or s >= c else c for s, c in zip(since, claimed, strict=True)]

    @staticmethod
    def _wait_to_put(plant: Plant, load: int) -> int:
        # Only a put at a full Di fails for a rule (assemblies always fit at Unload): carry
        # on with the task (the plant goes straight to the put) once a free slot is there.
        i = load - 1
        if load <= plant.n_types and (
            len(plant.input_buffer[i]) + plant.input_reserved[i] >= plant.input_capacity
        ):
            return IDLE_TASK
        return load

    @staticmethod
    def _unchecked_times(plant: Plant, agv: int) -> list[float]:
        # Material request i is open while a part i waits that no other empty AGV is already
        # on its way to load (claimed or not: each takes the oldest part when it loads), and
        # dates from that part's arrival; assembly requests are the plant's.
        times = list(plant.request_since)
        tasks, loads = plant.agv_task, plant.agv_load
        for i in range(plant.n_types):
            heading = sum(
                1 for k in range(len(tasks)) if k != agv and tasks[k] == i + 1 and loads[k] == EMPTY
            )
            queue = plant.warehouse[i]
            times[i] = queue[heading] if len(queue) > heading else -1.0
        return times

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        """Pick one of ``requests`` (non-empty list of open request ids) for ``agv``."""
        raise NotImplementedError
