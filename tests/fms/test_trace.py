"""Tests for fms.trace: a traced run equals an untraced one, the trace agrees with the plant,
and the archive round-trips without pickle and refuses what is not a trace."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import dispatchers
from fms.layout import Layout, load_layout
from fms.run import RunResult, simulate
from fms.scenario import Scenario, load_scenario
from fms.trace import TRACE_FORMAT, Trace, TraceError, TraceRecorder, load_trace, save_trace

HORIZON = 1500.0



@pytest.fixture(scope="module")
def slow() -> Scenario:
    return load_scenario("paper-slow")


@pytest.fixture(scope="module")
def traced(slow: Scenario, layout: Layout) -> RunResult:
    return simulate(
        slow, dispatchers.make("nsf"), seed=4, horizon_s=HORIZON, layout=layout, trace=True
    )


BREAKDOWNS = ("paper-breakdowns", "mod-sttf", 3, 5000.0)
"""Failing machines and AGVs, timed travel, and a rule that diverts AGVs (Plant.divert)."""


@pytest.fixture(scope="module")
def broken() -> RunResult:
    name, rule, seed, horizon = BREAKDOWNS
    return simulate(
        load_scenario(name), dispatchers.make(rule), seed=seed, horizon_s=horizon, trace=True
    )


@pytest.fixture(scope="module", params=["paper-slow", "paper-breakdowns"])
def observed(request: pytest.FixtureRequest) -> RunResult:
    """A traced run of the paper's model, and one with breakdowns, speeds and diversions."""
    result: RunResult = request.getfixturevalue(
        "traced" if request.param == "paper-slow" else "broken"
    )
    return result


def test_the_breakdowns_run_has_failures_and_diversions(broken: RunResult) -> None:
    # What makes it a test of the breakdowns-era plant: without these it would be vacuous.
    plant = broken.plant
    assert sum(plant.agv_failures) > 0 and sum(plant.machine_failures) > 0
    assert plant.travel_timed
    assert plant.controller.stats()["diversions"] > 0


@pytest.mark.parametrize(
    ("scenario", "rule"),
    [
        ("paper", "nsf"),
        ("paper-slow", "hqf"),
        ("paper-cap1", "random"),
        ("paper-fleet", "sttf-reassign"),
        ("paper-breakdowns", "mod-sttf"),
        ("paper-rush", "multi-attribute"),
        ("plant8", "nv"),
        ("plant8-zones", "nsf"),
    ],
)
def test_a_traced_run_has_the_results_of_an_untraced_one(scenario: str, rule: str) -> None:
    loaded = load_scenario(scenario)
    layout = load_layout(loaded.layout)
    plain = simulate(loaded, dispatchers.make(rule), seed=2, horizon_s=900, layout=layout)
    traced = simulate(
        loaded, dispatchers.make(rule), seed=2, horizon_s=900, layout=layout, trace=True
    )
    assert plain.trace is None and traced.trace is not None
    assert traced.summary == plain.summary
    assert traced.timeseries == plain.timeseries
    assert traced.plant.delivery_times == plain.plant.delivery_times


def test_a_traced_primitive_level_learner_learns_the_same(slow: Scenario, layout: Layout) -> None:
    plain = simulate(slow, dispatchers.make("flat-q"), seed=3, horizon_s=600, layout=layout)
    traced = simulate(
        slow, dispatchers.make("flat-q"), seed=3, horizon_s=600, layout=layout, trace=True
    )
    assert traced.summary == plain.summary
    assert traced.trace is not None and len(traced.trace.agv_time_s) > 1


def test_debug_checks_still_run_while_tracing(slow: Scenario, layout: Layout) -> None:
    result = simulate(
        slow, dispatchers.make("nsf"), seed=1, horizon_s=300, layout=layout, debug=True, trace=True
    )
    assert result.trace is not None


def test_the_last_rows_are_the_plant_at_the_end(observed: RunResult) -> None:
    trace, plant = observed.trace, observed.plant
    assert trace is not None
    assert trace.agv_location[-1].tolist() == plant.agv_location
    assert trace.agv_load[-1].tolist() == plant.agv_load
    assert trace.warehouse[-1].tolist() == [len(q) for q in plant.warehouse]
    assert trace.input_buffer[-1].tolist() == [len(q) for q in plant.input_buffer]
    assert trace.output_buffer[-1].tolist() == [len(q) for q in plant.output_buffer]
    delivered = {"paper-slow": 29, "paper-breakdowns": 31}[plant.scenario.name]
    assert int(trace.delivered[-1]) == observed.summary["assemblies_delivered"] == delivered


def test_the_trace_starts_at_zero_with_the_start_positions(
    traced: RunResult, slow: Scenario, layout: Layout
) -> None:
    trace = traced.trace
    assert trace is not None
    assert trace.agv_time_s[0] == 0.0 and trace.levels_time_s[0] == 0.0
    fresh = simulate(slow, dispatchers.make("nsf"), seed=4, horizon_s=1e-9, layout=layout)
    assert trace.agv_location[0].tolist() == fresh.plant.agv_location
    assert trace.agv_load[0].tolist() == [0] * slow.agvs.count
    assert int(trace.delivered[0]) == 0 and int(trace.warehouse[0].sum()) == 0


def test_levels_stay_within_capacity_and_match_the_plants_maxima(observed: RunResult) -> None:
    trace, plant = observed.trace, observed.plant
    assert trace is not None
    assert trace.input_buffer.min() >= 0 and trace.output_buffer.min() >= 0
    assert trace.input_buffer.max() <= plant.input_capacity
    assert trace.output_buffer.max() <= plant.output_capacity
    # The plant keeps its own maxima; a trace that missed a level change would fall short.
    assert trace.input_buffer.max(axis=0).tolist() == plant.max_input
    assert trace.output_buffer.max(axis=0).tolist() == plant.max_output
    assert int(trace.warehouse.sum(axis=1).max()) == plant.max_warehouse
    assert np.all(np.diff(trace.delivered) >= 0)


def test_times_ascend_and_rows_differ(observed: RunResult) -> None:
    trace = observed.trace
    assert trace is not None
    for times in (trace.agv_time_s, trace.levels_time_s):
        assert np.all(np.diff(times) >= 0) and times[-1] <= trace.horizon_s
    agv_state = np.hstack([trace.agv_location, trace.agv_load])
    assert not np.any(np.all(agv_state[1:] == agv_state[:-1], axis=1))


def test_agvs_are_on_layout_nodes_and_move_one_edge_at_a_time(observed: RunResult) -> None:
    trace, layout = observed.trace, observed.plant.layout
    assert trace is not None
    location = trace.agv_location
    assert location.min() >= 0 and location.max() < len(layout.node_ids)
    moves = 0
    for before, after in zip(location[:-1].tolist(), location[1:].tolist(), strict=True):
        for a, b in zip(before, after, strict=True):
            if a != b:
                assert b in layout.successors[a], (a, b)
                moves += 1
    assert moves > 100


def test_loads_change_only_at_their_stations(observed: RunResult) -> None:
    trace, layout = observed.trace, observed.plant.layout
    assert trace is not None
    n = layout.n_types
    stations = layout.stations
    load = trace.agv_load
    location = trace.agv_location
    changed = np.argwhere(load[1:] != load[:-1])
    assert len(changed) > 0
    for row, agv in changed.tolist():
        old, new, where = int(load[row, agv]), int(load[row + 1, agv]), int(location[row + 1, agv])
        if old == 0 and new <= n:
            assert where == stations["Load"]
        elif old == 0:
            assert where == stations[f"P{new - n}"]
        elif old <= n:
            assert new == 0 and where == stations[f"D{old}"]
        else:
            assert new == 0 and where == stations["Unload"]


def test_save_and_load_round_trip_without_pickle(traced: RunResult, tmp_path: Path) -> None:
    trace = traced.trace
    assert trace is not None
    path = tmp_path / "trace.npz"
    save_trace(trace, path)
    back = load_trace(path)
    for name in ("agv_time_s", "agv_location", "agv_load", "levels_time_s", "delivered"):
        assert np.array_equal(getattr(back, name), getattr(trace, name)), name
    assert back.meta == trace.meta
    assert back.meta["format"] == TRACE_FORMAT and back.meta["seed"] == 4
    assert back.agv_location.dtype == np.int8 and back.agv_time_s.dtype == np.float64
    with np.load(path, allow_pickle=False) as archive:
        assert json.loads(str(archive["meta"]))["scenario"] == "paper-slow"


def test_row_lookup_is_the_row_in_force(traced: RunResult) -> None:
    trace = traced.trace
    assert trace is not None
    t = float(trace.agv_time_s[10])
    assert trace.agv_row(t) == 10
    assert trace.agv_row(t - 1e-9) == 9 or trace.agv_time_s[9] == t
    assert trace.agv_row(-1.0) == 0 and trace.levels_row(HORIZON) == len(trace.levels_time_s) - 1


def test_a_recorder_skips_events_that_change_nothing(slow: Scenario, layout: Layout) -> None:
    from fms.plant import Plant

    plant = Plant(slow, layout, dispatchers.make("nsf"), seed=1)
    recorder = TraceRecorder(plant)
    recorder.observe()
    recorder.observe()
    assert recorder.rows == 2  # one row per table: the start
    plant.agv_location[0] = layout.successors[plant.agv_location[0]][0]
    recorder.observe()
    assert recorder.rows == 3


def _archive(path: Path, members: dict[str, np.ndarray]) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        for name, values in members.items():
            with archive.open(f"{name}.npy", "w") as member:
                np.lib.format.write_array(member, values)


def test_load_refuses_what_is_not_a_trace(traced: RunResult, tmp_path: Path) -> None:
    with pytest.raises(TraceError, match="no such file"):
        load_trace(tmp_path / "missing.npz")
    text = tmp_path / "text.npz"
    text.write_text("hello")
    with pytest.raises(TraceError, match=r"not a trace \(not a numpy \.npz archive"):
        load_trace(text)
    other = tmp_path / "other.npz"
    _archive(other, {"x": np.zeros(3)})
    with pytest.raises(TraceError, match=r"not a trace \(no agv_time_s, "):
        load_trace(other)
    trace = traced.trace
    assert trace is not None
    future = tmp_path / "future.npz"
    save_trace(Trace(**{**trace.__dict__, "meta": {**trace.meta, "format": 99}}), future)
    with pytest.raises(TraceError, match="trace format 99, this version reads 1"):
        load_trace(future)
    pickled = tmp_path / "pickled.npz"
    names = ("agv_time_s", "agv_location", "agv_load", "levels_time_s", "warehouse")
    members = {name: getattr(trace, name) for name in names}
    members |= {name: getattr(trace, name) for name in ("input_buffer", "output_buffer")}
    members["delivered"] = trace.delivered
    _archive(pickled, {**members, "meta": np.array([{"format": 1}], dtype=object)})
    with pytest.raises(TraceError, match=r"not a readable trace .*allow_pickle=False"):
        load_trace(pickled)


def test_rows_moved_into_arrays_in_chunks_are_the_same_rows(
    traced: RunResult, slow: Scenario, layout: Layout, monkeypatch: pytest.MonkeyPatch
) -> None:
    import fms.trace

    monkeypatch.setattr(fms.trace, "CHUNK_ROWS", 7)
    chunked = simulate(
        slow, dispatchers.make("nsf"), seed=4, horizon_s=HORIZON, layout=layout, trace=True
    )
    assert chunked.trace is not None and traced.trace is not None
    for name in ("agv_time_s", "agv_location", "agv_load", "levels_time_s", "warehouse"):
        assert np.array_equal(getattr(chunked.trace, name), getattr(traced.trace, name)), name
