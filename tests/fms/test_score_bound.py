"""The score's bound in ``summary.json``: the full fleet's mix ceiling, or the flow-time
bound."""

from __future__ import annotations

import pytest

from dispatchers import make
from fms.run import simulate
from fms.scenario import load_scenario


@pytest.mark.parametrize("rule", ["nsf-v0", "mod-sttf-v0"])
def test_a_flow_time_scenarios_bound_is_the_flow_time_bound_and_no_run_beats_it(
    rule: str,
) -> None:
    summary = simulate(load_scenario("plant8"), make(rule), seed=2, horizon_s=6000.0).summary
    assert summary["score_name"] == "flow_time"
    assert summary["score_bound"] == summary["flow_time_bound_s"]
    assert summary["score"] > summary["score_bound"] > 0


def test_a_throughput_scenarios_bound_is_the_full_fleets_mix_ceiling() -> None:
    summary = simulate(load_scenario("paper-fleet"), make("nsf"), seed=1, horizon_s=3000.0).summary
    assert summary["score_bound"] == summary["bound_mix_full_fleet_per_min"]
    assert summary["score"] == summary["throughput_mix_per_min"]
