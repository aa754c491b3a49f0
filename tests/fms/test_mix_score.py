"""The throughput score credits only the demanded mix (docs/model.md section 7.2): adversaries
that abandon part types lose to NSF, and nobody beats the mix ceiling (section 8.2)."""

from __future__ import annotations

import math

import pytest

import dispatchers
from dispatchers.rules import NearestStationFirst
from fms.actions import IDLE_TASK
from fms.layout import load_layout
from fms.metrics import WindowMeasures, ceiling
from fms.plant import Plant
from fms.run import simulate
from fms.scenario import Scenario, load_scenario, replace_in

THROUGHPUT_SCENARIOS = (
    "paper",
    "paper-cap1",
    "paper-slow",
    "paper-slow-6agv",
    "paper-slow-zones",
    "paper-fleet",
    "paper-breakdowns",
    "plant8-zones",
)
"""Every built-in scenario scored by throughput, the suite's included."""

HORIZONS = {"paper": 3000.0, "paper-cap1": 3000.0}
"""Horizons of the adversary runs: 1 ms actions make the paper's plant costly to simulate."""

HORIZON = 20_000.0


class CheapestTypeOnly(NearestStationFirst):
    """Adversary: NSF over the requests of the part type with the cheapest cycle alone, with
    ``check_room`` off, so that it carries parts ahead of room. On a fleet-bound plant it
    delivers the most assemblies any dispatcher can, all of one type."""

    def __init__(self) -> None:
        super().__init__(check_room=False)
        self.cheapest = -1

    def bind(self, plant: Plant, rng: object) -> None:  # type: ignore[override]
        super().bind(plant, rng)  # type: ignore[arg-type]
        costs = ceiling(plant.scenario, plant.layout).fleet_seconds
        self.cheapest = min(range(len(costs)), key=costs.__getitem__)

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        n = plant.n_types
        mine = [r for r in requests if r % n == self.cheapest]
        if not mine:
            return IDLE_TASK - 1  # decide() adds 1: idle
        return super().choose(plant, agv, mine)


def _scenario(name: str) -> Scenario:
    return load_scenario(name)


def _horizon(name: str) -> float:
    return HORIZONS.get(name, HORIZON)


@pytest.mark.parametrize("name", THROUGHPUT_SCENARIOS)
def test_serving_only_the_cheapest_type_scores_below_nsf(name: str) -> None:
    scenario = _scenario(name)
    assert scenario.metrics.score == "throughput"
    for seed in (1, 2):
        picker = simulate(scenario, CheapestTypeOnly(), seed=seed, horizon_s=_horizon(name))
        nsf = simulate(scenario, dispatchers.make("nsf"), seed=seed, horizon_s=_horizon(name))
        p, q = picker.summary, nsf.summary
        # It abandons three types (or seven): the mix it delivers is none, and the mark says so.
        assert p["score"] == 0.0, (name, seed)
        assert p["score"] < q["score"], (name, seed)
        others = [i + 1 for i in range(scenario.n_types) if i != picker.plant.controller.cheapest]
        # Under zone control its waiting AGVs block the ring and nothing is delivered at all.
        assert set(others) <= set(p["underserved_types"]), (name, seed)


def test_on_paper_slow_the_type_4_cycle_beats_nsf_raw_and_loses_on_the_score() -> None:
    # The plan that the old ceiling rewarded: every AGV on type 4's cycle (docs/model.md §8.4).
    scenario = _scenario("paper-slow")
    picker = simulate(scenario, CheapestTypeOnly(), seed=1, horizon_s=30_000.0)
    nsf = simulate(scenario, dispatchers.make("nsf"), seed=1, horizon_s=30_000.0)
    assert picker.plant.controller.cheapest == 3  # type 4
    p, q = picker.summary, nsf.summary
    assert p["throughput_per_min"] > q["throughput_per_min"]
    assert p["throughput_credited_per_min"] > q["throughput_credited_per_min"]
    assert p["score"] == 0.0 < q["score"]
    shares = p["served_share_by_type"]
    assert shares[:3] == [0.0, 0.0, 0.0] and shares[3] > 0.35
    assert q["underserved_types"] == [] and min(q["served_share_by_type"]) > 0.08


def _noise(bound_per_min: float, window_s: float) -> float:
    """Three standard deviations of a Poisson count at the bound's rate over the window, per
    minute: what the window's own arrivals and assembly times can add."""
    count = bound_per_min * window_s / 60.0
    return 3.0 * math.sqrt(count) * 60.0 / window_s


RULES = ("nsf", "fcfs", "hqf", "mod-sttf", "sttf-reassign", "multi-attribute")


@pytest.mark.parametrize("name", THROUGHPUT_SCENARIOS)
def test_no_dispatcher_scores_above_the_mix_ceiling_beyond_sampling_noise(name: str) -> None:
    scenario = _scenario(name)
    bound = ceiling(scenario, load_layout(scenario.layout), window=(1000.0, _horizon(name)))
    deciders = [dispatchers.make(rule) for rule in RULES] + [CheapestTypeOnly()]
    for decider in deciders:
        s = simulate(scenario, decider, seed=3, horizon_s=_horizon(name)).summary
        window = s["horizon_s"] - s["warmup_s"]
        assert s["score_bound"] == pytest.approx(bound.mix_per_min)
        assert s["score"] <= bound.mix_per_min + _noise(bound.mix_per_min, window), (
            name,
            type(decider).__name__,
        )


def test_withholding_all_but_one_type_in_the_warm_up_gains_nothing() -> None:
    # The warm-up adversary on the score: withhold every type but 4 until the window opens,
    # then serve as NSF; the backlog is not credited, and the mix is no higher than NSF's.
    scenario = replace_in(load_scenario("paper-slow"), **{"metrics.warmup_s": 5000.0})

    class WithholdAllButFour(NearestStationFirst):
        def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
            if plant.now < 5000.0:
                requests = [r for r in requests if r % plant.n_types == 3] or requests[:0]
                if not requests:
                    return IDLE_TASK - 1
            return super().choose(plant, agv, requests)

    for seed in (1, 2):
        adversary = simulate(scenario, WithholdAllButFour(), seed=seed, horizon_s=30_000.0)
        honest = simulate(scenario, dispatchers.make("nsf"), seed=seed, horizon_s=30_000.0)
        gain = adversary.summary["score"] - honest.summary["score"]
        # Within the assemblies in process at the window's ends (a few per type).
        assert gain * 25_000 / 60 <= 16, (seed, gain)


def test_the_mix_is_the_arrivals_times_the_worst_served_share() -> None:
    measures = WindowMeasures(
        credited=(10, 30, 0, 5),
        arrived=100,
        in_system_integral=0.0,
        offered=(20, 40, 0, 40),
        delivered=(11, 30, 0, 5),
    )
    # Type 3 had no arrivals: it asks for nothing. Type 4 is served worst, 5 of 40.
    assert measures.served_share[:2] == (0.5, 0.75) and math.isnan(measures.served_share[2])
    assert measures.mix_count() == 100 * 5 / 40
    # Type 4's share of the deliveries, 5/45, is below half its demand share, 40/100.
    assert measures.underserved() == (4,)


def test_nsf_on_paper_slow_pins_the_score_and_the_served_mix() -> None:
    s = simulate(_scenario("paper-slow"), dispatchers.make("nsf"), seed=1, horizon_s=20_000).summary
    assert s["score"] == s["throughput_mix_per_min"] == pytest.approx(1.3192052561309815, abs=0)
    assert s["arrivals_by_type"] == [916, 1299, 1064, 1498]
    assert s["delivered_by_type"] == [131, 133, 132, 131]
    assert s["score_bound"] == pytest.approx(1.668520578420467, abs=0)
    assert s["underserved_types"] == []
