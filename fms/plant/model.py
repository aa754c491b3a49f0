"""The simulated plant: warehouse, machines with their buffers, AGVs, as SimPy processes.

The plant knows nothing about who decides: at each decision point it asks its controller
(``Controller`` below). Every public attribute of ``Plant`` is state that deciders may read;
only the plant writes it. ``Plant`` is assembled from the modules of ``fms.plant``, one
concept each: ``state`` (what there is, and the questions deciders ask of it), ``requests``
(claims, requests, diversions), ``machines`` (arrivals and machines), ``agvs`` (the AGV
processes); this module binds the controller, starts the processes and runs them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from fms.control import Decider, Level
from fms.layout import Layout
from fms.plant.agvs import Vehicles
from fms.scenario import Scenario


@runtime_checkable
class Controller(Decider, Protocol):
    """What the plant needs from a decider. Dispatchers and learners implement it.

    A ``fms.control.Decider`` (its ``level`` and ``decide``) that ``bind`` attaches to a run.
    It sits beside ``Plant`` because each names the other; ``Decider``, ``Level`` and
    ``ControllerError`` are in ``fms.control``, below both.
    """

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run before it starts; ``rng`` is the run's dispatcher stream."""
        ...


class Plant(Vehicles):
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
        super().__init__(scenario, layout, controller, seed=seed, debug=debug)
        n = self.n_types
        agvs = scenario.agvs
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
