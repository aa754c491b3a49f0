"""The multi-agent taxi of the paper's Section 6, as a testbed (``docs/testbeds.md`` section 5).

One package holds the testbed: ``sim`` (the grid, the taxis, the passengers), ``scenario``
(its scenario files; the built-ins in ``data/``), ``rules`` (the nearest-passenger rule),
``graph`` (the learners' task graph and state abstractions, the paper's Figure 12),
``learners`` (the hierarchical and flat learners) and ``bench`` (their speed,
``python -m testbeds.taxi.bench``). This module is its plug: :data:`TESTBED`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from testbeds.base import Controller, Controllers, Outcome, ProgressCallback
from testbeds.taxi import scenario as taxi_scenario
from testbeds.taxi.scenario import TaxiScenario
from testbeds.taxi.sim import TIMESERIES_COLUMNS, TaxiSim, check_conservation

_HRL = "testbeds.taxi.learners:TaxiHRL"

CONTROLLERS = Controllers(
    "taxi",
    "the taxi",
    (
        Controller("single-hrl-v0", _HRL, {"mode": "single"}),
        Controller("selfish-hrl-v0", _HRL, {"mode": "selfish"}),
        Controller("coop-hrl-v0", _HRL, {"mode": "coop"}),
        Controller("com-coop-hrl-v0", _HRL, {"mode": "com-coop"}),
        Controller("flat-q-v0", "testbeds.taxi.learners:TaxiFlatQ"),
        Controller("nearest-passenger-v0", "testbeds.taxi.rules:NearestPassenger"),
    ),
    method="act",
)
"""The registered dispatcher ids that run on the taxi, and what each builds here: the
paper's learners as taxi learners (their ``mode`` fixed by the id, in place of the registry's
plant defaults) and the taxi's rule. Every other id is refused here by name."""


class TaxiTestbed:
    """The multi-agent taxi: horizons in steps, taxis as agents."""

    name = "taxi"
    horizon_unit = "steps"
    baselines: tuple[str, ...] = ("nearest-passenger-v0",)
    controllers = CONTROLLERS

    def builtin_scenarios(self) -> list[str]:
        """``testbeds/taxi/data/*.toml``."""
        return taxi_scenario.builtin_scenarios()

    def load_scenario(self, source: str | Path) -> TaxiScenario:
        """``testbeds.taxi.scenario.load_scenario``."""
        return taxi_scenario.load_scenario(source)

    def scenario_to_toml(self, scenario: Any) -> str:
        """``testbeds.taxi.scenario.scenario_to_toml``."""
        return taxi_scenario.scenario_to_toml(scenario)

    def check(self, scenario: Any, source: str) -> None:
        """A taxi scenario names no other file: nothing more to check."""

    def agents(self, scenario: Any) -> int:
        """The taxi count."""
        return int(scenario.taxis)

    def counts(self, scenario: Any) -> dict[str, int]:
        """The learners' table sizes and the flat state space (``testbeds.taxi.graph.counts``)."""
        from testbeds.taxi.graph import counts

        return counts(scenario)

    def simulate(
        self,
        scenario: Any,
        controller: Any,
        *,
        seed: int,
        horizon: float,
        debug: bool = False,
        progress: ProgressCallback | None = None,
    ) -> Outcome:
        """Run ``horizon`` steps (an integer count) with ``controller`` driving every taxi."""
        steps = int(horizon)
        if steps != horizon or steps < 1:
            raise ValueError(f"horizon must be a positive whole number of steps (got {horizon})")
        sim = TaxiSim(scenario, controller, seed=seed)
        chunks = 50 if progress is not None else 1
        for k in range(1, chunks + 1):
            until = steps if k == chunks else steps * k // chunks
            if debug:
                for t in range(sim.now + 1, until + 1):
                    sim.run(t)
                    check_conservation(sim)
            else:
                sim.run(until)
            if progress is not None:
                progress(float(until))
        check_conservation(sim)
        sim.finish()
        return Outcome(summary=sim.summary(), columns=TIMESERIES_COLUMNS, rows=sim.rows)


TESTBED = TaxiTestbed()
"""The taxi testbed, as ``testbeds.TESTBEDS`` names it."""
