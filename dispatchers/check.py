"""``check_dispatcher``: the checks every dispatcher, built-in or plugin, must pass."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import simpy

from dispatchers.base import Dispatcher
from fms.actions import IDLE_TASK
from fms.control import Level
from fms.plant import Controller, Plant
from fms.run import simulate
from fms.scenario import Scenario, load_scenario


class DispatcherCheckError(AssertionError):
    """A dispatcher failed one of ``check_dispatcher``'s checks."""


@dataclass
class _Recorder:
    """Wraps a dispatcher: checks every answer is legal and records the decision trace."""

    inner: Dispatcher
    trace: list[tuple[float, int, int]]
    plant: Plant | None = None

    @property
    def level(self) -> Level:
        return self.inner.level

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        self.plant = plant
        self.inner.bind(plant, rng)
        # The plant looks the optional hook up on its controller: pass the inner one's on.
        hook = getattr(self.inner, "request_opened", None)
        if hook is not None:
            self.request_opened = hook

    def decide(self, agv: int) -> int | simpy.Event:
        answer = self.inner.decide(agv)
        if isinstance(answer, simpy.Event):
            # A deferred decision: check and record its value when it comes.
            if answer.callbacks is None:
                self._check(agv, answer.value)
            else:
                answer.callbacks.append(lambda event: self._check(agv, event.value))
            return answer
        self._check(agv, answer)
        return answer

    def _check(self, agv: int, answer: object) -> None:
        plant = self.plant
        assert plant is not None
        name = type(self.inner).__name__
        if not isinstance(answer, int) or isinstance(answer, bool):
            raise DispatcherCheckError(
                f"{name} answered {answer!r} ({type(answer).__name__}) for AGV {agv}: "
                "an action is an int"
            )
        if self.inner.level == Level.TASK:
            if not 0 <= answer < plant.n_task_actions:
                raise DispatcherCheckError(
                    f"{name} chose task {answer} for AGV {agv}: "
                    f"tasks are 0..{plant.n_task_actions - 1}"
                )
            if answer != IDLE_TASK and not plant.is_open(answer):
                raise DispatcherCheckError(
                    f"{name} chose task {answer} for AGV {agv} at t={plant.now:.3f}, "
                    f"but its request is not open (open: {[r + 1 for r in plant.open_requests()]})"
                )
        elif not 0 <= answer < plant.n_actions:
            raise DispatcherCheckError(
                f"{name} chose primitive {answer} for AGV {agv}: "
                f"primitives are 0..{plant.n_actions - 1}"
            )
        self.trace.append((plant.now, agv, answer))


def _comparable(summary: dict[str, object]) -> str:
    # JSON text, so that NaN equals NaN and nested values compare exactly.
    kept = {key: value for key, value in summary.items() if not key.startswith("wall")}
    return json.dumps(kept, sort_keys=True, default=repr)


def check_dispatcher(
    factory: Callable[[], Controller],
    *,
    scenario: Scenario | str = "paper",
    seed: int = 7,
    horizon_s: float = 600.0,
) -> dict[str, object]:
    """Check a dispatcher the way the benchmark relies on it; raise on the first failure.

    Checks: it is a ``Controller`` of a known level; every answer is a legal action of its
    level (a task-level dispatcher only chooses idle or an open request); a full run keeps
    the plant's invariants after every event; two runs with the same seed make exactly the
    same decisions and give the same summary.

    Args:
        factory: makes a fresh dispatcher, e.g. ``lambda: make("nsf")``.
        scenario: the scenario to check on (a name, path or ``Scenario``).
        seed: the seed of both runs.
        horizon_s: simulated seconds of each run.

    Returns:
        The summary of the first run.
    """
    plant_scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
    traces: list[list[tuple[float, int, int]]] = []
    summaries: list[dict[str, object]] = []
    for _ in range(2):
        dispatcher = factory()
        if not isinstance(dispatcher, Controller):
            raise DispatcherCheckError(
                f"{type(dispatcher).__name__} is not a dispatcher: it needs level, bind() "
                "and decide()"
            )
        if dispatcher.level not in (Level.TASK, Level.PRIMITIVE):
            raise DispatcherCheckError(
                f"{type(dispatcher).__name__}.level is {dispatcher.level!r}; "
                f"allowed: {[level.value for level in Level]}"
            )
        recorder = _Recorder(inner=dispatcher, trace=[])
        result = simulate(plant_scenario, recorder, seed=seed, horizon_s=horizon_s, debug=True)
        traces.append(recorder.trace)
        summaries.append(result.summary)
    if not traces[0]:
        raise DispatcherCheckError(
            "the dispatcher made no decision (never asked, or its deferred events never fired)"
        )
    if traces[0] != traces[1]:
        differences = [(a, b) for a, b in zip(*traces, strict=False) if a != b]
        where = (
            f"first difference: {differences[0][0]} vs {differences[0][1]}"
            if differences
            else f"{len(traces[0])} vs {len(traces[1])} decisions"
        )
        raise DispatcherCheckError(
            f"not deterministic under seed {seed}: decision traces differ ({where}); "
            "draw all randomness from the rng given to bind()"
        )
    if _comparable(summaries[0]) != _comparable(summaries[1]):
        raise DispatcherCheckError(f"not deterministic under seed {seed}: summaries differ")
    return summaries[0]
