"""Running the plant: in process with a controller (the fast path), or stepped from outside.

``simulate`` runs a whole horizon with an in-process controller. ``Stepper`` hands every
decision to its caller instead: the caller asks which AGV decides next, answers with an action,
and the simulation runs on to the next decision. Both drive the very same ``Plant``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import simpy
from simpy.core import URGENT
from simpy.events import PENDING

from fms.answer import Answer
from fms.control import Level
from fms.layout import Layout, load_layout
from fms.metrics import TimeseriesRecorder, summarize
from fms.plant import Controller, Plant
from fms.scenario import Scenario
from fms.trace import Trace, TraceRecorder


@dataclass
class RunResult:
    """What one run produced.

    Attributes:
        summary: the figures of ``fms.metrics.summarize``.
        timeseries: one row of ``fms.metrics.timeseries_columns`` per window.
        plant: the plant at the end of the run, for inspection.
        trace: the run's trace (``fms.trace``) if it was traced, else None.
    """

    summary: dict[str, object]
    timeseries: list[tuple[float, ...]]
    plant: Plant
    trace: Trace | None = None


def layout_for(scenario: Scenario, layout: Layout | None = None) -> Layout:
    """The layout object for ``scenario``: the one given, or loaded from ``scenario.layout``."""
    return layout if layout is not None else load_layout(scenario.layout)


def _check_horizon(horizon_s: float) -> None:
    if not horizon_s > 0:
        raise ValueError(f"horizon must be a positive number of seconds (got {horizon_s})")


def simulate(
    scenario: Scenario,
    controller: Controller,
    *,
    seed: int,
    horizon_s: float,
    layout: Layout | None = None,
    debug: bool = False,
    trace: bool = False,
) -> RunResult:
    """Run ``scenario`` for ``horizon_s`` simulated seconds with ``controller`` deciding.

    Args:
        scenario: the plant's parameters.
        controller: decides for every AGV.
        seed: the run's seed (common random numbers across controllers).
        horizon_s: simulated seconds to run.
        layout: the scenario's layout if already loaded (saves reloading in sweeps).
        debug: check the plant's invariants after every event.
        trace: record the AGVs and levels at every event (``fms.trace``); the results are
            those of an untraced run.
    """
    _check_horizon(horizon_s)
    plant = Plant(scenario, layout_for(scenario, layout), controller, seed=seed, debug=debug)
    recorder = TimeseriesRecorder(plant, scenario.metrics.window_s)
    plant.env.process(recorder.process())
    tracer = TraceRecorder(plant) if trace else None
    plant.run(until=horizon_s, observer=tracer.observe if tracer is not None else None)
    plant.check_invariants()
    recorder.sample()
    return RunResult(
        summary=summarize(plant, horizon_s=horizon_s),
        timeseries=recorder.rows,
        plant=plant,
        trace=tracer.trace(horizon_s) if tracer is not None else None,
    )


@dataclass
class _Deferred:
    """A controller that defers every decision to the stepper's caller."""

    level: Level
    pending: deque[tuple[int, Answer]] = field(default_factory=deque)
    env: simpy.Environment | None = None

    answers: list[Answer | None] = field(default_factory=list)

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        self.env = plant.env
        self.answers = [None] * plant.n_agvs

    def decide(self, agv: int) -> simpy.Event:
        event = self.answers[agv]
        # Any: SimPy types ``callbacks`` as a list and sets it to None once the event is
        # processed; compiled code (setup.py) would check the declared type on reading it.
        waiting: Any = event
        if event is not None and waiting.callbacks is None:
            # Its last answer has been processed (Stepper.act sees to that before the AGV
            # can decide again) and nothing refers to it any more: the AGV waits on it
            # again, untriggered, rather than on a new event (a good part of a step's cost).
            waiting.callbacks = []
            waiting._value = PENDING
        else:
            # The AGV's first decision, or its last answer not processed yet (never the case:
            # one decision per AGV at a time, answered before it can decide again): a fresh
            # event, as before.
            assert self.env is not None
            event = self.answers[agv] = Answer(self.env)
        self.pending.append((agv, event))
        return event


@dataclass
class _DeferredOpenings(_Deferred):
    """``_Deferred`` that also hears of every request that opens (``request_opened``), and
    keeps the openings for the stepper's caller, in the order the plant delivered them."""

    opened: deque[int] = field(default_factory=deque)

    def request_opened(self, request: int) -> None:
        self.opened.append(request)


class Stepper:
    """Steps the plant one decision at a time from outside, with no threads.

    Usage::

        stepper = Stepper(scenario, seed=1, horizon_s=600, level=Level.TASK)
        while (agv := stepper.next_agent()) is not None:
            stepper.act(choose(stepper.plant, agv))
        result = stepper.result()

    Args:
        scenario: the plant's parameters.
        seed: the run's seed; the same seed gives the same streams as ``simulate``.
        horizon_s: simulated seconds after which ``next_agent`` returns None.
        level: whether actions are task codes or primitive codes.
        layout: the scenario's layout if already loaded.
        debug: check the invariants after every event.
        openings: also stop when a request opens (task level): the plant then delivers each
            opening to ``openings``, as it calls an in-process controller's
            ``request_opened``, and ``next_agent`` returns with no AGV awaiting a decision
            while ``openings`` holds one (``fms.envs.fleet`` answers them by diverting).
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        seed: int,
        horizon_s: float,
        level: Level,
        layout: Layout | None = None,
        debug: bool = False,
        openings: bool = False,
    ) -> None:
        _check_horizon(horizon_s)
        self._controller = (
            _DeferredOpenings(level=level) if openings else _Deferred(level=level)
        )
        self.openings: deque[int] = (
            self._controller.opened if isinstance(self._controller, _DeferredOpenings) else deque()
        )
        """The requests whose opening the caller has not handled yet (with ``openings``)."""
        self.plant = Plant(
            scenario, layout_for(scenario, layout), self._controller, seed=seed, debug=debug
        )
        self.horizon_s = horizon_s
        self._recorder = TimeseriesRecorder(self.plant, scenario.metrics.window_s)
        self.plant.env.process(self._recorder.process())
        # SimPy's event queue and step method, read once: the environment keeps the same
        # queue list all its life, and looking both up again at every decision cost about
        # 300 instructions a step (python -m fms.envs.bench --instructions).
        self._queue: list[Any] = self.plant.env._queue
        self._env_step = self.plant.env.step

    @property
    def timeseries(self) -> list[tuple[float, ...]]:
        """The time-series rows recorded so far."""
        return self._recorder.rows

    def next_agent(self) -> int | None:
        """Run until an AGV awaits a decision and return it; None once the horizon is reached.

        With ``openings``, it returns -1 while ``openings`` holds a request the caller has
        not handled (an opening comes before any decision still pending).
        """
        env = self.plant.env
        pending = self._controller.pending
        opened = self.openings
        debug = self.plant.debug
        horizon = self.horizon_s
        queue = self._queue  # read as env.peek() does, without its call at every event
        step = self._env_step
        while True:
            # An opening first: if one was delivered while an answer was being taken up, it
            # happened before any decision still pending was asked.
            if opened:
                return -1
            if pending:
                return pending[0][0]
            if not queue or queue[0][0] > horizon:
                # Events at exactly the horizon are part of the run, as in Plant.run.
                if env.now < horizon:
                    env.run(until=horizon)
                return None
            step()
            if debug:
                self.plant.check_invariants()

    def act(self, action: int, then: Callable[[], None] | None = None) -> None:
        """Answer the decision of the AGV that ``next_agent`` returned.

        ``then``, if given, is called once the answer is scheduled and before the AGV takes
        it up: a diversion made there (``Plant.divert``) comes after the answer, as it does
        when an in-process controller diverts another AGV inside ``decide`` and returns.
        """
        pending = self._controller.pending
        if not pending:
            raise RuntimeError("no AGV is awaiting a decision; call next_agent() first")
        _, event = pending.popleft()
        env = self.plant.env
        queue = self._queue
        if then is None and (not queue or queue[0][0] > env._now or queue[0][1] != URGENT):
            # Nothing is due now ahead of an urgent event scheduled now, so scheduling the
            # answer would make it the very next event processed: process it here, as
            # ``Environment.step`` would, without the round trip through the event queue
            # (a good part of a stepped primitive's cost). The AGV resumes with the same
            # state and the same event order as by the queue.
            taken: Any = event  # Any: as in ``_Deferred.decide``
            taken._ok = True
            taken._value = action
            callbacks, taken.callbacks = taken.callbacks, None
            for callback in callbacks:
                callback(event)
            if self.plant.debug:
                self.plant.check_invariants()
            return
        event.answer(action)
        if then is not None:
            then()
        # Rule: the AGV takes its action up (declaring its task, claiming what it serves)
        # before the next decision is handed out, as it does when a controller answers at
        # once; otherwise two AGVs deciding at the same instant could claim the same request.
        debug = self.plant.debug
        while not event.processed:
            env.step()
            if debug:
                self.plant.check_invariants()

    def result(self) -> RunResult:
        """The run's figures so far (call after ``next_agent`` returned None)."""
        self.plant.check_invariants()
        self._recorder.sample()
        return RunResult(
            summary=summarize(self.plant, horizon_s=self.plant.env.now),
            timeseries=self._recorder.rows,
            plant=self.plant,
        )
