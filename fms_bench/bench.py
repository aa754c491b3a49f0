"""``fms-bench bench``: the model's speed against a bare SimPy loop, measured in one process.

Both are timed in the same process, alternately, best of ``repeat``: the ratio of the two
costs is what to read on a noisy machine; the absolute rates move with the machine.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import simpy

from dispatchers import make, resolve
from fms.control import ProcessGenerator
from fms.run import simulate
from fms.scenario import Scenario


@dataclass(frozen=True)
class BenchResult:
    """The benchmark's figures.

    Attributes:
        primitive_actions: primitive AGV actions in one model run.
        model_s: best wall time of the model run.
        bare_s: best wall time of a bare SimPy loop of as many timeout events.
    """

    primitive_actions: int
    model_s: float
    bare_s: float

    @property
    def actions_per_s(self) -> float:
        """Primitive AGV actions simulated per wall-clock second."""
        return self.primitive_actions / self.model_s

    @property
    def bare_events_per_s(self) -> float:
        """Bare SimPy timeout events per wall-clock second."""
        return self.primitive_actions / self.bare_s

    @property
    def cost_ratio(self) -> float:
        """Model cost per primitive action, in bare SimPy events."""
        return self.model_s / self.bare_s


def _bare_loop(events: int) -> float:
    env = simpy.Environment()

    def process() -> ProcessGenerator:
        timeout = env.timeout
        for _ in range(events):
            yield timeout(0.001)

    env.process(process())
    start = time.perf_counter()
    env.run()
    return time.perf_counter() - start


def run_bench(
    scenario: Scenario, *, dispatcher: str, seed: int, horizon_s: float, repeat: int
) -> BenchResult:
    """Time the model and the bare loop ``repeat`` times each, alternately; keep the best."""
    dispatcher_id = resolve(dispatcher).id
    model_times = []
    bare_times = []
    actions = 0
    for _ in range(repeat):
        start = time.perf_counter()
        result = simulate(scenario, make(dispatcher_id), seed=seed, horizon_s=horizon_s)
        model_times.append(time.perf_counter() - start)
        actions = int(result.summary["primitive_actions"])  # type: ignore[call-overload]
        bare_times.append(_bare_loop(actions))
    return BenchResult(primitive_actions=actions, model_s=min(model_times), bare_s=min(bare_times))
