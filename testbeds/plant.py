"""The manufacturing plant (``fms/``) as a testbed: the default plug."""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

from fms.layout import Layout, load_layout
from fms.metrics import TimeseriesRecorder, summarize
from fms.plant import Plant
from fms.scenario import Scenario, builtin_scenarios, check_layout, load_scenario, scenario_to_toml
from fms.trace import Trace, TraceRecorder, save_trace
from testbeds.base import Controllers, Outcome, ProgressCallback

PROGRESS_CHUNKS = 50
"""A run with a progress callback is simulated in this many chunks of simulated time."""


@functools.lru_cache(maxsize=16)
def _layout(source: str) -> Layout:
    """Layouts are immutable: load each once per process, not once per run."""
    return load_layout(source)


def _save_trace(trace: Trace, path: Path) -> None:
    """Write the trace under a temporary name, then rename: a reader never sees half a file."""
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        save_trace(trace, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


class PlantTestbed:
    """The plant of ``docs/model.md``: horizons in simulated seconds, AGVs as agents."""

    name = "plant"
    horizon_unit = "s"
    baselines: tuple[str, ...] = ()
    controllers = Controllers(
        "plant", "the plant (testbed 'plant')", registered=True, method="decide"
    )
    """Every registered id builds its own entry point here (the industrial rules, the AGV
    learners, every plugin), unless that entry point is another testbed's controller."""
    traces = True
    """``simulate`` takes ``trace_path`` (``fms-bench run --trace``, ``fms.trace``)."""

    def builtin_scenarios(self) -> list[str]:
        """``fms/data/scenarios/*.toml``."""
        return builtin_scenarios()

    def load_scenario(self, source: str | Path) -> Scenario:
        """``fms.scenario.load_scenario``."""
        return load_scenario(source)

    def scenario_to_toml(self, scenario: Any) -> str:
        """``fms.scenario.scenario_to_toml``."""
        return scenario_to_toml(scenario)

    def check(self, scenario: Any, source: str) -> None:
        """A bad layout file, or a scenario that does not fit it, fails before any run."""
        check_layout(scenario, load_layout(scenario.layout), source=source)

    def agents(self, scenario: Any) -> int:
        """The AGV count."""
        return int(scenario.agvs.count)

    def simulate(
        self,
        scenario: Any,
        controller: Any,
        *,
        seed: int,
        horizon: float,
        debug: bool = False,
        progress: ProgressCallback | None = None,
        trace_path: Path | None = None,
    ) -> Outcome:
        """Run the plant as ``fms.run.simulate`` does, in chunks of simulated time.

        ``Plant.run(until=t)`` may be called repeatedly; the events and random draws are the
        same however the horizon is cut, so the results are bit-identical to ``simulate``'s
        (the tests check it). With ``progress``, the horizon is cut into ``PROGRESS_CHUNKS``
        chunks and ``progress(t)`` is called after each.

        With ``trace_path``, the run is traced (``fms.trace``: the same events and draws, so
        the same results) and its trace written there atomically before the summary is made.
        """
        if not horizon > 0:
            raise ValueError(f"horizon must be a positive number of seconds (got {horizon})")
        plant = Plant(scenario, _layout(scenario.layout), controller, seed=seed, debug=debug)
        recorder = TimeseriesRecorder(plant, scenario.metrics.window_s)
        plant.env.process(recorder.process())
        tracer = TraceRecorder(plant) if trace_path is not None else None
        observer = tracer.observe if tracer is not None else None
        if progress is None:
            plant.run(until=horizon, observer=observer)
        else:
            for k in range(1, PROGRESS_CHUNKS + 1):
                until = horizon if k == PROGRESS_CHUNKS else horizon * k / PROGRESS_CHUNKS
                plant.run(until=until, observer=observer)
                progress(until)
        plant.check_invariants()
        recorder.sample()
        if tracer is not None and trace_path is not None:
            _save_trace(tracer.trace(horizon), trace_path)
        summary: dict[str, Any] = {"testbed": self.name, "horizon_unit": self.horizon_unit}
        summary.update(summarize(plant, horizon_s=horizon))
        summary["headline"] = "throughput_per_min"
        summary["headline_value"] = summary["throughput_per_min"]
        return Outcome(summary=summary, columns=recorder.columns, rows=recorder.rows)


TESTBED = PlantTestbed()
"""The plant testbed, as ``testbeds.TESTBEDS`` names it."""
