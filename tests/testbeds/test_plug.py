"""The testbed plug: one table, scenarios that name their testbed, one result shape."""

from __future__ import annotations

from pathlib import Path

import pytest

import testbeds
from fms.scenario import Scenario, ScenarioError
from testbeds.taxi.scenario import TaxiScenario


def test_every_built_in_scenario_loads_through_the_one_loader() -> None:
    names = testbeds.builtin_scenarios()
    assert {"paper", "paper-slow", "taxi-rate5", "taxi-rate10", "taxi-rate20"} <= set(names)
    assert len(names) == len(set(names))  # one namespace across testbeds
    assert isinstance(testbeds.load_scenario("paper"), Scenario)
    taxi = testbeds.load_scenario("taxi-rate20")
    assert isinstance(taxi, TaxiScenario) and taxi.rate == 20.0 and taxi.taxis == 2
    assert testbeds.of(taxi).name == "taxi" and testbeds.of(Scenario()).name == "plant"


def test_a_file_names_its_testbed_or_inherits_it_through_extends(tmp_path: Path) -> None:
    own = tmp_path / "three.toml"
    own.write_text('testbed = "taxi"\nname = "three"\ntaxis = 3\n')
    child = tmp_path / "child.toml"
    child.write_text('extends = "three.toml"\nname = "child"\nrate = 7\n')
    builtin_child = tmp_path / "busy.toml"
    builtin_child.write_text('extends = "taxi-rate10"\nname = "busy"\nrate = 2\n')
    plant = tmp_path / "plant.toml"
    plant.write_text('extends = "paper"\nname = "mine"\n')
    assert testbeds.load_scenario(own).taxis == 3
    loaded = testbeds.load_scenario(child)
    assert (loaded.name, loaded.taxis, loaded.rate) == ("child", 3, 7.0)
    assert testbeds.load_scenario(builtin_child).rate == 2.0
    assert isinstance(testbeds.load_scenario(plant), Scenario)


def test_an_unknown_testbed_is_refused_with_the_allowed_ones(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('testbed = "tram"\nname = "bad"\n')
    with pytest.raises(ScenarioError) as error:
        testbeds.load_scenario(path)
    allowed = "plant, taxi, trash"
    assert str(error.value) == f"{path}: testbed = 'tram' is not a testbed (allowed: {allowed})"


def test_taxi_scenario_keys_are_checked_by_name(tmp_path: Path) -> None:
    path = tmp_path / "typo.toml"
    path.write_text('extends = "taxi-rate10"\nname = "typo"\ntaxi = 3\n')
    with pytest.raises(ScenarioError) as error:
        testbeds.load_scenario(path)
    assert str(error.value).startswith(
        f"{path}: taxi: unknown key; did you mean 'taxis'? allowed: testbed, name,"
    )
    path.write_text('extends = "taxi-rate10"\nname = "slow"\nrate = 0.5\n')
    with pytest.raises(ScenarioError, match=r"rate must be a number of steps >= 1 \(got 0.5\)"):
        testbeds.load_scenario(path)
    path.write_text('extends = "taxi-rate10"\nname = "r"\n[reward]\ndelivry = 3\n')
    with pytest.raises(ScenarioError, match=r"reward\.delivry: unknown key; did you"):
        testbeds.load_scenario(path)


def test_a_taxi_scenario_round_trips_through_its_toml(tmp_path: Path) -> None:
    testbed = testbeds.get("taxi")
    scenario = testbed.load_scenario("taxi-rate5")
    path = tmp_path / "scenario.toml"
    path.write_text(testbed.scenario_to_toml(scenario))
    assert testbeds.load_scenario(path) == scenario
    assert path.read_text().startswith('testbed = "taxi"\n')


def test_every_testbed_returns_the_same_kind_of_outcome() -> None:
    from dispatchers.rules import NearestStationFirst
    from testbeds.taxi.rules import NearestPassenger

    for scenario, controller, horizon in (
        (testbeds.load_scenario("paper"), NearestStationFirst(), 600.0),
        (testbeds.load_scenario("taxi-rate10"), NearestPassenger(), 12_000.0),
    ):
        testbed = testbeds.of(scenario)
        outcome = testbed.simulate(scenario, controller, seed=1, horizon=horizon)
        summary = outcome.summary
        for key in ("testbed", "horizon_unit", "primitive_actions", "headline", "headline_value"):
            assert key in summary
        assert summary["headline_value"] == summary[summary["headline"]]
        assert all(len(row) == len(outcome.columns) for row in outcome.rows)
        assert outcome.rows[-1][0] == horizon  # the clock column ends at the horizon


def test_the_taxi_arrivals_reading_is_checked_by_name(tmp_path: Path) -> None:
    path = tmp_path / "stations.toml"
    path.write_text('extends = "taxi-rate10"\nname = "s"\narrivals = "station"\n')
    with pytest.raises(ScenarioError) as error:
        testbeds.load_scenario(path)
    assert str(error.value) == (
        f"{path}: arrivals must be one of 'grid', 'per-station' (got 'station')"
    )
    path.write_text('extends = "taxi-rate10"\nname = "s"\narrivals = 4\n')
    with pytest.raises(ScenarioError, match=r"arrivals must be a string \(got int 4\)"):
        testbeds.load_scenario(path)
    assert testbeds.load_scenario("taxi-rate10").arrivals == "grid"
    for rate in (5.0, 10.0, 20.0):
        per_station = testbeds.load_scenario(f"taxi-rate{rate:g}-per-station")
        assert (per_station.arrivals, per_station.rate) == ("per-station", rate)
