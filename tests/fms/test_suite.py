"""The suite's plant features: travel time from distance, breakdowns, changing demand, the
larger plant and the suite scenarios themselves (docs/model.md §3.4, §4.6, §4.7,
§10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dispatchers
from fms.control import Level
from fms.layout import load_layout
from fms.metrics import arrival_rates, ceiling
from fms.plant import AgvActivity, MachineState
from fms.run import Stepper, simulate
from fms.scenario import ScenarioError, load_scenario, replace_in, scenario_from_dict
from fms.scenario import suite_scenarios as listed_suite
from fms.streams import RunStreams

SUITE = ("paper-breakdowns", "paper-fleet", "paper-rush", "plant8", "plant8-zones")


# --------------------------------------------------------------------------- travel time


def test_a_move_takes_its_length_over_the_speed_and_handling_its_mean() -> None:
    scenario = replace_in(
        load_scenario("paper"),
        **{
            "agvs.count": 1,
            "agvs.start": ("x100y60",),
            "agvs.speed_m_s": 2.0,
            "agvs.handling_mean_s": 7.0,
            "agvs.primitive_sd_s": 0.0,
        },
    )
    stepper = Stepper(scenario, seed=1, horizon_s=1e6, level=Level.PRIMITIVE)
    plant, layout = stepper.plant, stepper.plant.layout
    lengths = set()
    for _ in range(40):
        assert stepper.next_agent() == 0
        loc, now = plant.agv_location[0], plant.now
        move = next(m for m in (1, 0, 2) if layout.branch[loc][plant.agv_heading[0]][m] >= 0)
        stepper.act(move)
        assert stepper.next_agent() == 0
        length = math.dist(layout.xy[loc], layout.xy[plant.agv_location[0]])
        assert plant.now - now == pytest.approx(length / 2.0, abs=1e-9)
        lengths.add(length)
        # An unload that fails (nothing is carried) takes the handling time.
        now = plant.now
        stepper.act(3)
        assert stepper.next_agent() == 0
        assert plant.now - now == pytest.approx(7.0, abs=1e-9)
        stepper.act(4)  # idle, so the next loop starts at a decision
    assert lengths == {5.0, 10.0}  # both of the layout's spacings were driven


def test_the_ceiling_of_a_timed_plant_counts_metres_and_handling() -> None:
    fleet = load_scenario("paper-fleet")
    layout = load_layout("paper")
    bound = ceiling(fleet, layout)
    paper = ceiling(load_scenario("paper"), layout)
    # The paper's legs in moves, here in metres at 1 m/s (5 and 10 m edges) plus 4 x 10 s.
    for moves_s, timed_s in zip(paper.fleet_seconds, bound.fleet_seconds, strict=True):
        moves = round(moves_s / 0.001) - 4
        assert 5 * moves + 40 <= timed_s <= 10 * moves + 40
    assert bound.fleet_seconds == pytest.approx((480.0, 560.0, 520.0, 440.0))


# --------------------------------------------------------------------------- breakdowns


def test_failure_streams_leave_the_other_streams_as_they_were() -> None:
    streams = RunStreams.from_seed(7, n_machines=4, n_agvs=4)
    old = np.random.SeedSequence(7).spawn(5)  # the spawn before failures existed
    assert streams.arrivals.random() == np.random.default_rng(old[0]).random()
    assert streams.part_types.random() == np.random.default_rng(old[1]).random()
    first = np.random.default_rng(old[2].spawn(4)[0]).standard_normal()
    assert streams.assembly[0].standard_normal() == first


def breakdown_scenario() -> object:
    return replace_in(
        load_scenario("paper-fleet"),
        **{
            "breakdowns.machine_mtbf_s": 300.0,
            "breakdowns.machine_repair_mean_s": 200.0,
            "breakdowns.agv_mtbf_s": 400.0,
            "breakdowns.agv_repair_mean_s": 300.0,
        },
    )


def test_breakdowns_conserve_parts_and_keep_common_random_numbers() -> None:
    broken = breakdown_scenario()
    result = simulate(broken, dispatchers.make("nsf"), seed=3, horizon_s=8000, debug=True)
    plain = simulate(load_scenario("paper-fleet"), dispatchers.make("nsf"), seed=3, horizon_s=8000)
    s = result.summary
    assert s["machine_failures"] > 0 and s["agv_failures"] > 0
    assert 0 < s["agv_availability"] < 1 and 0 < s["machine_availability"] < 1
    assert s["agv_time_shares"]["broken"] == pytest.approx(1 - s["agv_availability"])
    # The same arrivals, part for part, with or without failures.
    assert result.plant.arrived_by_type == plain.plant.arrived_by_type
    assert [row[3] for row in result.timeseries] == [row[3] for row in plain.timeseries]
    assert plain.summary["agv_failures"] == 0 and plain.summary["agv_availability"] == 1.0


def test_a_broken_machine_holds_its_part_and_a_broken_agv_its_load() -> None:
    stepper_scenario = breakdown_scenario()
    stepper = Stepper(stepper_scenario, seed=5, horizon_s=20_000, level=Level.TASK)
    plant = stepper.plant
    rule = dispatchers.make("nsf")
    rule.bind(plant, np.random.default_rng(0))
    seen_down = seen_broken_loaded = False
    while (agv := stepper.next_agent()) is not None:
        stepper.act(rule.decide(agv))
        for i in range(plant.n_types):
            if plant.machine_state[i] == MachineState.DOWN:
                seen_down = True
                assert plant.machine_item[i] is not None
        for k in range(plant.n_agvs):
            if plant.agv_broken[k] and plant.agv_load[k]:
                seen_broken_loaded = True
        plant.check_invariants()
    assert seen_down and seen_broken_loaded


def test_the_ceiling_stretches_with_breakdowns() -> None:
    layout = load_layout("paper")
    base = ceiling(load_scenario("paper"), layout)
    broken = replace_in(
        load_scenario("paper"),
        **{"breakdowns.machine_mtbf_s": 900.0, "breakdowns.machine_repair_mean_s": 300.0},
    )
    # Machine-bound types lose a quarter of their rate: 1 + 300 / 900 = 4/3.
    assert ceiling(broken, layout).rate_limit_per_min == pytest.approx(
        (3.0, 2.5 * 0.75, 2.5 * 0.75, 2.0 * 0.75)
    )
    assert base.per_min == 10.0


def test_bad_breakdown_settings_name_the_key() -> None:
    with pytest.raises(ScenarioError, match=r"breakdowns\.agv_mtbf_s must be a time > 0"):
        scenario_from_dict({"breakdowns": {"agv_mtbf_s": 0.0}})
    with pytest.raises(ScenarioError, match=r"breakdowns\.machine_repair_mean_s must be"):
        scenario_from_dict({"breakdowns": {"machine_repair_mean_s": -1.0}})


# --------------------------------------------------------------------------- changing demand


def test_a_schedule_changes_rate_and_mix_and_leaves_earlier_arrivals_alone() -> None:
    paper = load_scenario("paper")
    rush = replace_in(
        paper,
        **{
            "arrivals.schedule": (
                {"from_s": 3000.0, "interarrival_mean_s": 2.0, "part_mix": [1.0, 0, 0, 0]},
            )
        },
    )
    nsf = dispatchers.make
    a = simulate(paper, nsf("nsf"), seed=2, horizon_s=6000)
    b = simulate(rush, nsf("nsf"), seed=2, horizon_s=6000)
    before = [row[3] for row in a.timeseries if row[0] <= 3000]
    assert [row[3] for row in b.timeseries if row[0] <= 3000] == before
    start = a.timeseries[4][3]  # arrivals by 3000 s
    # Twice the rate after 3000 s, every new part of type 1.
    assert (b.plant.parts_arrived - start) == pytest.approx(
        2 * (a.plant.parts_arrived - start), rel=0.02
    )
    assert b.plant.arrived_by_type[1:] == [x for x in _types_by(a, 3000.0)]


def _types_by(result: object, t: float) -> list[int]:
    """Per type 2..4, parts that arrived by ``t`` (from the run's warehouse and shop)."""
    plant = result.plant  # type: ignore[attr-defined]
    stepper = Stepper(plant.scenario, seed=plant.seed, horizon_s=t, level=Level.TASK)
    rule = dispatchers.make("nsf")
    rule.bind(stepper.plant, np.random.default_rng(0))
    while (agv := stepper.next_agent()) is not None:
        stepper.act(rule.decide(agv))
    return stepper.plant.arrived_by_type[1:]


def test_schedule_errors_name_the_phase() -> None:
    phases = [
        {"from_s": 500.0, "interarrival_mean_s": 3.0},
        {"from_s": 400.0, "interarrival_mean_s": 3.0},
    ]
    with pytest.raises(ScenarioError, match=r"arrivals\.schedule\[1\]\.from_s must be after"):
        scenario_from_dict({"arrivals": {"schedule": phases}})
    with pytest.raises(ScenarioError, match=r"arrivals\.schedule\[0\]\.frm_s: unknown key"):
        scenario_from_dict({"arrivals": {"schedule": [{"frm_s": 1.0}]}})


def test_arrival_rates_average_the_phases_over_the_window() -> None:
    rush = load_scenario("paper-rush")
    base = arrival_rates(rush)
    assert sum(base) == pytest.approx(1 / 150)
    # 2000..20000 s: 4000 s at 1/150, 3000 s at 1/80, 11000 s at 1/150.
    total = sum(arrival_rates(rush, (2000.0, 20000.0)))
    assert total == pytest.approx((15000 / 150 + 3000 / 80) / 18000)


# --------------------------------------------------------------------------- the suite


def test_the_suite_is_the_five_scenarios_with_both_kinds_of_score() -> None:
    assert tuple(listed_suite()) == SUITE
    scores = {name: load_scenario(name).metrics.score for name in SUITE}
    assert set(scores.values()) == {"throughput", "flow_time"}


def test_plant8_is_a_larger_plant() -> None:
    layout = load_layout("plant8")
    scenario = load_scenario("plant8")
    assert layout.n_types == 8 and len(layout.node_ids) == 69
    assert 8 <= scenario.agvs.count <= 12 and load_scenario("plant8-zones").agvs.count <= 12


@pytest.mark.parametrize("name", SUITE)
def test_every_rule_runs_on_every_suite_scenario(name: str) -> None:
    scenario = load_scenario(name)
    layout = load_layout(scenario.layout)
    for rule in ("fcfs", "hqf", "nsf", "mroqs", "random"):
        s = simulate(scenario, dispatchers.make(rule), seed=1, horizon_s=3000, layout=layout)
        assert s.summary["score_name"] == scenario.metrics.score
        assert not math.isnan(s.summary["score"])  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["paper-breakdowns", "paper-rush", "plant8-zones"])
def test_suite_runs_are_deterministic(name: str) -> None:
    scenario = load_scenario(name)
    first = simulate(scenario, dispatchers.make("random"), seed=9, horizon_s=4000)
    again = simulate(scenario, dispatchers.make("random"), seed=9, horizon_s=4000)
    assert first.summary == again.summary
    assert first.timeseries == again.timeseries


def test_a_repair_still_open_at_the_horizon_counts_up_to_it() -> None:
    scenario = replace_in(
        load_scenario("paper-fleet"),
        **{"breakdowns.agv_mtbf_s": 50.0, "breakdowns.agv_repair_mean_s": 1e5},
    )
    result = simulate(scenario, dispatchers.make("nsf"), seed=1, horizon_s=3000)
    plant = result.plant
    assert all(plant.agv_broken)  # every AGV broke down for good
    # Each AGV broke down within its first minutes of work, and its repair counts up to
    # the horizon (a leg cut short by the failure is not counted, as at the horizon).
    broken = [row[AgvActivity.BROKEN] for row in plant.agv_time]
    assert all(2000.0 < b < 3000.0 for b in broken), broken
    assert sum(sum(row) for row in plant.agv_time) <= 6 * 3000.0 + 1e-6
    assert result.summary["agv_availability"] < 0.5


def test_the_flow_time_bound_is_a_floor() -> None:
    from fms.metrics import flow_time_bound

    paper = load_scenario("paper")
    # 20 % x 15 s + 28 % x 24 s + 22 % x 24 s + 30 % x 30 s of assembly, plus milliseconds.
    floor = flow_time_bound(paper, load_layout("paper"))
    assert 24.0 < floor < 24.1
    plant8 = load_scenario("plant8")
    layout = load_layout("plant8")
    for rule in ("nsf", "fcfs"):
        s = simulate(plant8, dispatchers.make(rule), seed=2, horizon_s=8000, layout=layout).summary
        assert s["flow_time_bound_s"] == flow_time_bound(plant8, layout, window=(2000.0, 8000.0))
        assert s["flow_time_bound_s"] < s["flow_time_little_s"]


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    machine_mtbf=st.sampled_from([math.inf, 60.0, 400.0]),
    agv_mtbf=st.sampled_from([math.inf, 30.0, 300.0]),
    speed=st.sampled_from([0.0, 0.5, 3.0]),
    rush=st.booleans(),
    zones=st.booleans(),
    rule=st.sampled_from(["fcfs", "hqf", "nsf", "mroqs", "random"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_suite_settings_together_keep_every_invariant(
    machine_mtbf: float,
    agv_mtbf: float,
    speed: float,
    rush: bool,
    zones: bool,
    rule: str,
    seed: int,
) -> None:
    schedule = ({"from_s": 300.0, "interarrival_mean_s": 1.0, "part_mix": [0.7, 0.1, 0.1, 0.1]},)
    scenario = replace_in(
        load_scenario("paper"),
        **{
            "breakdowns.machine_mtbf_s": machine_mtbf,
            "breakdowns.machine_repair_mean_s": 50.0,
            "breakdowns.agv_mtbf_s": agv_mtbf,
            "breakdowns.agv_repair_mean_s": 40.0,
            "agvs.speed_m_s": speed,
            "agvs.handling_mean_s": 2.0 if speed else 0.0,
            "agvs.zone_control": zones,
            "arrivals.schedule": schedule if rush else (),
        },
    )
    result = simulate(scenario, dispatchers.make(rule), seed=seed, horizon_s=900, debug=True)
    plant = result.plant
    where = plant.parts_in_system()
    assert sum(where.values()) == plant.parts_arrived  # broken loads and machines included
    assert result.summary["score"] == result.summary["throughput_mix_per_min"]
    # The mix credits no more than every credited delivery.
    assert result.summary["score"] <= result.summary["throughput_credited_per_min"] + 1e-12
    assert result.summary["throughput_credited_per_min"] <= result.summary["throughput_per_min"]
