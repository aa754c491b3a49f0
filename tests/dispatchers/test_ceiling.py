"""No dispatcher beats the throughput ceiling on a long run."""

from __future__ import annotations

import pytest

from dispatchers import make
from dispatchers.registry import INDUSTRIAL_RULES, LEARNERS
from fms.run import simulate
from fms.scenario import load_scenario

# A run sees sampled, not mean, times and starts with empty buffers that it may drain at the
# end: over 40,000 s on paper-slow that noise stays within 2 % of the ceiling.
NOISE_MARGIN = 1.02


@pytest.mark.parametrize("dispatcher", [*INDUSTRIAL_RULES, *LEARNERS])
def test_a_long_run_stays_below_the_ceiling(dispatcher: str) -> None:
    result = simulate(load_scenario("paper-slow"), make(dispatcher), seed=1, horizon_s=40000.0)
    summary = result.summary
    throughput = float(summary["throughput_per_min"])  # type: ignore[arg-type]
    bound = float(summary["bound_per_min"])  # type: ignore[arg-type]
    assert 0.0 <= throughput <= bound * NOISE_MARGIN, (dispatcher, throughput, bound)
