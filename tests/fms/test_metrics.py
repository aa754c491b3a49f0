"""Tests for fms.metrics: the throughput ceiling, the time series and the run summary."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dispatchers
from fms.layout import Layout
from fms.metrics import TIMESERIES_COLUMNS, ceiling, timeseries_columns
from fms.plant import AgvActivity, MachineState
from fms.run import RunResult, simulate
from fms.scenario import Scenario, load_scenario, replace_in


@pytest.fixture(scope="module")
def run(paper: Scenario, layout: Layout) -> RunResult:
    return simulate(paper, dispatchers.make("nsf"), seed=6, horizon_s=3000, layout=layout)


# --------------------------------------------------------------------------- ceiling


def test_paper_ceiling_is_ten_per_minute(paper: Scenario, layout: Layout) -> None:
    bound = ceiling(paper, layout)
    # 15 parts a minute: M1 arrival-bound at 3/min, M2 and M3 machine-bound at 2.5/min,
    # M4 at 2/min.
    assert bound.per_min == 10.0
    assert bound.rate_limit_per_min == pytest.approx((3.0, 2.5, 2.5, 2.0))
    assert not bound.fleet_bound


def fleet_seconds_by_hand(scenario: Scenario, layout: Layout) -> list[float]:
    """t_i from the layout: loaded legs, an empty leg to the nearest pick-up after each
    drop, four load/unload actions, every one at the mean primitive time."""
    d = layout.distance
    s = layout.stations
    pickups = ["Load", "P1", "P2", "P3", "P4"]
    out = []
    for i in range(1, 5):
        moves = d[s["Load"]][s[f"D{i}"]] + d[s[f"P{i}"]][s["Unload"]]
        moves += min(d[s[f"D{i}"]][s[p]] for p in pickups)
        moves += min(d[s["Unload"]][s[p]] for p in pickups)
        out.append((moves + 4) * scenario.agvs.primitive_mean_s)
    return out


def test_slow_ceiling_is_fleet_bound(layout: Layout) -> None:
    slow = load_scenario("paper-slow")
    s, d = layout.stations, layout.distance
    # The legs, in moves, read off the layout.
    assert [d[s["Load"]][s[f"D{i}"]] for i in range(1, 5)] == [22, 26, 26, 22]
    assert [d[s[f"P{i}"]][s["Unload"]] for i in range(1, 5)] == [20, 24, 20, 16]
    # After each drop at Di the nearest pick-up is Pi, two moves on; after Unload it is Load.
    assert d[s["Unload"]][s["Load"]] == 22
    t = fleet_seconds_by_hand(slow, layout)
    assert t == [140.0, 156.0, 148.0, 132.0]  # (moves + 4) * 2 s
    bound = ceiling(slow, layout)
    assert bound.fleet_seconds == pytest.approx(t)
    assert bound.fleet_bound
    # Greedy, cheapest first: type 4 (132 s) needs 2/min * 132 s = 4.4 AGVs > 4, so the four
    # AGVs deliver 4 / 132 per second, 60 * 4 / 132 = 20/11 per minute, and nothing else.
    assert bound.per_min == pytest.approx(60.0 * 4 / 132)
    assert bound.per_min == pytest.approx(1.8181818181818183)


def test_ceiling_scales_with_the_fleet(layout: Layout) -> None:
    slow = load_scenario("paper-slow")
    one = replace_in(slow, **{"agvs.count": 1, "agvs.start": ("x100y60",)})
    assert ceiling(one, layout).per_min == pytest.approx(60.0 / 132)
    # Enough AGVs and the machines bind again: 2/min of type 4 costs 4.4 AGVs, 3/min of
    # type 1 another 7, 2.5/min of type 3 6.17, 2.5/min of type 2 6.5.
    many = replace_in(slow, **{"agvs.count": 30, "agvs.start": ()})
    assert ceiling(many, layout).per_min == pytest.approx(10.0)
    assert not ceiling(many, layout).fleet_bound


def test_fast_fleet_seconds_match_hand_count(paper: Scenario, layout: Layout) -> None:
    assert ceiling(paper, layout).fleet_seconds == pytest.approx(
        fleet_seconds_by_hand(paper, layout)
    )


# --------------------------------------------------------------------------- summary


def test_agv_time_shares_sum_to_one(run: RunResult) -> None:
    shares = run.summary["agv_time_shares"]
    assert isinstance(shares, dict)
    assert set(shares) == {a.name.lower() for a in AgvActivity}
    assert sum(shares.values()) == pytest.approx(1.0)
    assert all(0.0 <= x <= 1.0 for x in shares.values())
    assert run.summary["agv_utilisation"] == pytest.approx(1.0 - shares["idle"] - shares["waiting"])
    # Without zone control nobody waits; with 1 ms actions the AGVs mostly idle.
    assert shares["waiting"] == 0.0
    assert shares["idle"] > 0.9
    # Every AGV's accounted time is the horizon, less at most the action running at the end.
    for row in run.plant.agv_time:
        assert 3000.0 - 1.5 <= sum(row) <= 3000.0


def test_machine_time_shares_sum_to_one(run: RunResult) -> None:
    shares = run.summary["machine_time_shares"]
    assert isinstance(shares, list) and len(shares) == 4
    for machine in shares:
        assert set(machine) == {m.name.lower() for m in MachineState}
        assert sum(machine.values()) == pytest.approx(1.0)
    # M4 (30 s assemblies, 2/min offered against 4.5/min of part 4) is busy nearly always.
    assert shares[3]["busy"] > 0.9


def test_throughput_counts_deliveries_after_warmup(run: RunResult) -> None:
    plant = run.plant
    warmup = plant.scenario.metrics.warmup_s
    after = [t for t in plant.delivery_times if t > warmup]
    assert run.summary["assemblies_after_warmup"] == len(after)
    assert run.summary["throughput_per_min"] == pytest.approx(len(after) * 60.0 / (3000 - warmup))
    assert run.summary["warmup_s"] == warmup
    assert run.summary["assemblies_delivered"] == len(plant.delivery_times)
    throughput, bound = run.summary["throughput_per_min"], run.summary["bound_per_min"]
    assert isinstance(throughput, float) and isinstance(bound, float)
    assert run.summary["share_of_bound"] == pytest.approx(throughput / bound)
    assert plant.delivery_times == sorted(plant.delivery_times)


def test_short_run_is_measured_from_the_start(paper: Scenario, layout: Layout) -> None:
    result = simulate(paper, dispatchers.make("nsf"), seed=6, horizon_s=600, layout=layout)
    assert result.summary["warmup_s"] == 0.0
    delivered = result.plant.assemblies_delivered
    assert result.summary["throughput_per_min"] == pytest.approx(delivered * 60.0 / 600)


def test_flow_times_and_levels(run: RunResult) -> None:
    plant = run.plant
    s = run.summary
    assert len(plant.flow_times) == len(plant.shop_times) == plant.assemblies_delivered
    # An assembly's time in the shop is part of its time since arrival, and it took at
    # least a (truncated) assembly.
    assert all(f >= sh > 0 for f, sh in zip(plant.flow_times, plant.shop_times, strict=True))
    assert s["flow_time_mean_s"] == pytest.approx(np.mean(plant.flow_times))
    assert isinstance(s["wip_mean"], float) and s["wip_mean"] > 0
    assert s["input_buffer_max"] == plant.max_input
    for mean, most in zip(s["input_buffer_mean"], s["input_buffer_max"], strict=True):  # type: ignore[call-overload]
        assert 0.0 <= mean <= most
    # Time at nodes and time by activity count the same actions (a leg's travel is booked
    # when the leg ends, so a leg cut by the horizon may differ by its few moves).
    node_time = s["agv_node_time_s"]
    assert isinstance(node_time, dict)
    assert sum(node_time.values()) == pytest.approx(
        sum(sum(row) for row in plant.agv_time), abs=1.0
    )


# --------------------------------------------------------------------------- time series


def test_timeseries_rows_per_window(run: RunResult) -> None:
    plant = run.plant
    window = plant.scenario.metrics.window_s
    rows = run.timeseries
    columns = timeseries_columns(plant.n_types)
    assert columns[: len(TIMESERIES_COLUMNS)] == TIMESERIES_COLUMNS
    assert all(len(row) == len(columns) for row in rows)
    # 3000 s is five 600 s windows; the one that ends at the horizon is recorded too.
    assert [row[0] for row in rows] == [600.0, 1200.0, 1800.0, 2400.0, 3000.0]
    times = np.array(plant.delivery_times)
    col = {name: i for i, name in enumerate(columns)}
    for row in rows:
        end = row[col["t_s"]]
        in_window = int(np.sum((times > end - window) & (times <= end)))
        assert row[col["throughput_per_min"]] == pytest.approx(in_window * 60.0 / window)
        assert row[col["assemblies_delivered"]] == int(np.sum(times <= end))
    assert rows[-1][col["assemblies_delivered"]] == plant.assemblies_delivered
    assert rows[-1][col["parts_arrived"]] == plant.parts_arrived
    assert rows[-1][col["reward"]] == pytest.approx(sum(plant.reward_total))
    assert rows[-1][col["wip"]] == plant.shop_wip()
    # The per-type counts are cumulative: the last row holds the run's totals.
    n = plant.n_types
    assert [rows[-1][col[f"arrived_t{i + 1}"]] for i in range(n)] == plant.offered_by_type
    assert [rows[-1][col[f"delivered_t{i + 1}"]] for i in range(n)] == plant.delivered_by_type


def test_timeseries_closes_a_short_last_window(paper: Scenario, layout: Layout) -> None:
    result = simulate(paper, dispatchers.make("nsf"), seed=6, horizon_s=1500, layout=layout)
    rows = result.timeseries
    assert [row[0] for row in rows] == [600.0, 1200.0, 1500.0]
    times = np.array(result.plant.delivery_times)
    last = int(np.sum(times > 1200.0))
    assert rows[-1][1] == pytest.approx(last * 60.0 / 300.0)


def test_timeseries_mean_matches_summary(run: RunResult) -> None:
    # With the warm-up at a window edge (1000 s is not one; 1200 s is), the windows after it
    # average to the run's throughput.
    plant = run.plant
    scenario = replace_in(plant.scenario, **{"metrics.warmup_s": 1200.0})
    result = simulate(
        scenario, dispatchers.make("nsf"), seed=6, horizon_s=3000, layout=plant.layout
    )
    after = [row[1] for row in result.timeseries if row[0] > 1200.0]
    assert math.isclose(np.mean(after), result.summary["throughput_per_min"])  # type: ignore[arg-type]


def test_an_open_zone_control_wait_counts_until_the_horizon() -> None:
    from fms.run import simulate as run
    from fms.scenario import load_scenario, replace_in

    scenario = replace_in(load_scenario("paper"), **{"agvs.zone_control": True})
    result = run(scenario, dispatchers.make("nsf"), seed=2, horizon_s=2000.0)
    plant = result.plant
    for k in range(plant.n_agvs):
        waited = plant.agv_time[k][AgvActivity.WAITING]
        # Every AGV's accounted time covers the horizon but for its action in flight.
        assert sum(plant.agv_time[k]) == pytest.approx(2000.0, abs=1.5)
        assert waited >= 0.0


def test_a_run_is_judged_against_the_fleet_its_controller_works_with(layout: Layout) -> None:
    slow = load_scenario("paper-slow")
    single = simulate(slow, dispatchers.make("single-hrl"), seed=1, horizon_s=200).summary
    # single-hrl parks three of the four AGVs: one AGV's ceiling, 60 / 132 per minute.
    assert single["working_agvs"] == 1
    assert ceiling(slow, layout, agvs=1).per_min == pytest.approx(60.0 / 132)
    assert single["bound_per_min"] == ceiling(slow, layout, agvs=1).per_min
    assert single["bound_full_fleet_per_min"] == pytest.approx(1.8181818181818183)
    assert single["share_of_bound"] == single["throughput_per_min"] / single["bound_per_min"]
    flat = simulate(slow, dispatchers.make("flat-q"), seed=1, horizon_s=200).summary
    assert flat["working_agvs"] == 1 and flat["bound_per_min"] == single["bound_per_min"]
    for name in ("nsf", "selfish-hrl"):
        whole = simulate(slow, dispatchers.make(name), seed=1, horizon_s=200).summary
        assert whole["working_agvs"] == 4
        assert whole["bound_per_min"] == whole["bound_full_fleet_per_min"]
        assert whole["bound_per_min"] == pytest.approx(1.8181818181818183)


# --------------------------------------------------------------------------- credited throughput


class WithholdTypeOne(dispatchers.TaskRule):
    """Adversary: serves no type-1 material before ``until``, then is NSF.

    The unbounded warehouse builds a type-1 backlog during the warm-up, which machine 1
    (faster than type-1 arrivals) drains inside the measured window.
    """

    def __init__(self, until: float) -> None:
        super().__init__()
        self.until = until

    def decide(self, agv: int) -> int:
        plant = self.plant
        assert plant is not None
        withhold = plant.now < self.until
        since = plant.request_since
        requests = [r for r in range(len(since)) if since[r] >= 0.0 and not (withhold and r == 0)]
        if not requests:
            return 0
        loc = plant.agv_location[agv]
        return 1 + min(
            requests, key=lambda r: (plant.distance(loc, plant.request_pickup_node(r)), r)
        )


def test_withholding_beats_the_ceiling_raw_but_not_credited(layout: Layout) -> None:
    scenario = replace_in(load_scenario("paper"), **{"metrics.warmup_s": 5000.0})
    for seed in (1, 2, 3):
        adversary = simulate(
            scenario, WithholdTypeOne(5000.0), seed=seed, horizon_s=20_000, layout=layout
        ).summary
        honest = simulate(
            scenario, dispatchers.make("nsf"), seed=seed, horizon_s=20_000, layout=layout
        ).summary
        # The attack works on the raw count: 5 % and more above the ceiling ...
        assert adversary["share_of_bound"] > 1.05, seed
        # ... and gains nothing credited: paired with NSF on the same arrivals, within the
        # parts in process at the window's ends.
        gain = adversary["throughput_credited_per_min"] - honest["throughput_credited_per_min"]
        assert gain * 15_000 / 60 <= 16, (seed, gain)
        assert adversary["credited_share_of_bound"] < 1.01, seed
        assert adversary["score_name"] == "throughput"
        # The score, the demanded mix, is credited too: no gain beyond the same few parts.
        assert adversary["score"] == adversary["throughput_mix_per_min"]
        mix_gain = adversary["score"] - honest["score"]
        assert mix_gain * 15_000 / 60 <= 16, (seed, mix_gain)


def test_credited_throughput_of_an_honest_rule_is_the_raw_one_up_to_the_window_ends(
    run: RunResult,
) -> None:
    s = run.summary
    window_s = s["horizon_s"] - s["warmup_s"]
    # At most a few parts per type in process at the window's two ends.
    assert abs(s["throughput_credited_per_min"] - s["throughput_per_min"]) * window_s / 60 <= 16
    assert s["throughput_credited_per_min"] <= s["throughput_per_min"] + 1e-12


def test_flow_time_score_is_littles_law_over_the_window(layout: Layout) -> None:
    scenario = replace_in(
        load_scenario("paper"),
        **{"metrics.score": "flow_time", "arrivals.interarrival_mean_s": 8.0},
    )
    result = simulate(scenario, dispatchers.make("nsf"), seed=3, horizon_s=6000, layout=layout)
    s = result.summary
    assert s["score_name"] == "flow_time"
    assert s["score"] == s["flow_time_little_s"]
    # Below saturation, Little's law and the window's delivered parts' mean flow time agree.
    plant = result.plant
    after = [f for t, f in zip(plant.delivery_times, plant.flow_times, strict=True) if t > 1000]
    assert s["flow_time_little_s"] == pytest.approx(float(np.mean(after)), rel=0.1)
    start = result.plant.at_warmup
    assert start is not None
    arrived = sum(result.plant.arrived_by_type) - sum(start.arrived)
    integral = result.plant.in_system_integral() - start.in_system_integral
    assert s["flow_time_little_s"] == integral / arrived
