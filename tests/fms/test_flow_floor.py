"""``fms.metrics.flow_time_floor``: travel plus assembly with no waiting, a bound no run beats."""

from __future__ import annotations

import math

import pytest

from dispatchers import make
from fms.layout import load_layout
from fms.metrics import flow_time_floor
from fms.run import simulate
from fms.scenario import load_scenario


def test_the_floor_of_paper_is_the_mixed_assembly_time_plus_the_loaded_legs() -> None:
    scenario = load_scenario("paper")
    layout = load_layout("paper")
    s = layout.stations
    expected = math.fsum(
        p
        * (
            a
            + (
                layout.distance[s["Load"]][s[f"D{i + 1}"]]
                + layout.distance[s[f"P{i + 1}"]][s["Unload"]]
                + 4
            )
            * 0.001
        )
        for i, (p, a) in enumerate(
            zip(scenario.arrivals.part_mix, scenario.machines.assembly_mean_s, strict=True)
        )
    )
    assert flow_time_floor(scenario, layout) == pytest.approx(expected, rel=1e-12)
    assert 24.0 < expected < 24.1


@pytest.mark.parametrize("rule", ["nsf-v0", "mod-sttf-v0"])
def test_no_run_beats_the_floor_and_the_summary_carries_it(rule: str) -> None:
    scenario = load_scenario("plant8")
    result = simulate(scenario, make(rule), seed=2, horizon_s=6000.0)
    summary = result.summary
    floor = flow_time_floor(
        scenario, load_layout(scenario.layout), window=(summary["warmup_s"], 6000.0)
    )
    assert summary["score_name"] == "flow_time" and summary["score_bound"] == floor
    assert summary["score"] > floor > 0


def test_a_throughput_scenarios_bound_is_the_full_fleets_ceiling() -> None:
    summary = simulate(load_scenario("paper-fleet"), make("nsf"), seed=1, horizon_s=3000.0).summary
    assert summary["score_bound"] == summary["bound_full_fleet_per_min"]
