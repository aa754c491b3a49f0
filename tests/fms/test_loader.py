"""The scenario-file loader: one merge rule, one wording per error, the testbed's new name."""

from __future__ import annotations

from pathlib import Path

import pytest

import testbeds
from fms.loader import FileError, ScenarioFiles, check_keys, coerce, merge, read_toml
from fms.scenario import ScenarioError, load_scenario, scenario_from_dict
from fms_bench.experiments import ExperimentError, parse_experiment
from fms_bench.settings import SettingsError, load_config


def test_tables_merge_key_by_key_at_every_depth_and_other_values_replace() -> None:
    base = {"a": 1, "t": {"x": 1, "u": {"p": 1, "q": 2}}, "list": [1, 2]}
    over = {"t": {"u": {"q": 3}}, "list": [3]}
    assert merge(base, over) == {"a": 1, "t": {"x": 1, "u": {"p": 1, "q": 3}}, "list": [3]}
    assert base["t"] == {"x": 1, "u": {"p": 1, "q": 2}}  # the base is left as it was


def test_one_wording_for_a_file_that_is_missing_or_not_toml(tmp_path: Path) -> None:
    missing = tmp_path / "none.toml"
    broken = tmp_path / "broken.toml"
    broken.write_text("[a\n")
    for error, read in (
        (ScenarioError, load_scenario),
        (SettingsError, load_config),
        (ScenarioError, testbeds.get("taxi").load_scenario),
    ):
        with pytest.raises(error) as info:
            read(missing)
        assert str(info.value) == f"{missing}: no such file"
        with pytest.raises(error, match=rf"^{broken}: not valid TOML: "):
            read(broken)


def test_unknown_keys_and_types_are_worded_once() -> None:
    with pytest.raises(FileError) as info:
        check_keys({"cuont": 1}, ["count", "start"], prefix="agvs.")
    assert str(info.value) == "agvs.cuont: unknown key; did you mean 'count'? allowed: count, start"
    with pytest.raises(FileError, match=r"^rate must be a number \(got str 'x'\)$"):
        coerce("x", float, "rate")
    assert coerce(3, float, "rate") == 3.0 and isinstance(coerce(3, float, "rate"), float)
    with pytest.raises(FileError, match="must be an integer"):
        coerce(True, int, "count")


def test_extends_follows_builtins_and_paths_and_refuses_cycles(tmp_path: Path) -> None:
    files = ScenarioFiles("testbeds.taxi", "data", error=ScenarioError)
    (tmp_path / "a.toml").write_text('extends = "b.toml"\nx = 1\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ScenarioError, match="extends cycle"):
        files.read(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text('extends = "taxi-rate10"\nrate = 3\n[reward]\nstep = -2\n')
    data = files.read(tmp_path / "c.toml")
    assert data["rate"] == 3 and data["reward"]["step"] == -2 and data["testbed"] == "taxi"
    with pytest.raises(ScenarioError, match=r"extends: unknown built-in scenario 'taxi-rate1';"):
        (tmp_path / "d.toml").write_text('extends = "taxi-rate1"\n')
        files.read(tmp_path / "d.toml")
    assert read_toml(tmp_path / "c.toml", "c")["rate"] == 3


@pytest.mark.parametrize("old", ["fms", "agv"])
def test_the_plants_old_names_are_refused_naming_the_new(tmp_path: Path, old: str) -> None:
    path = tmp_path / "old.toml"
    path.write_text(f'testbed = "{old}"\nextends = "paper"\n')
    expected = (
        f"{path}: testbed = {old!r}: the testbed is now called 'plant' (write testbed = \"plant\")"
    )
    for read in (testbeds.load_scenario, load_scenario):
        with pytest.raises(ScenarioError) as info:
            read(path)
        assert str(info.value) == expected
    with pytest.raises(ScenarioError, match="now called 'plant'"):
        scenario_from_dict({"testbed": old})
    with pytest.raises(ExperimentError) as experiment:
        parse_experiment("e", {"title": "t", "claim": "c", "testbed": old}, source="e.toml")
    assert str(experiment.value) == expected.replace(str(path), "e.toml")


def test_a_plant_file_may_name_its_testbed(tmp_path: Path) -> None:
    path = tmp_path / "named.toml"
    path.write_text('testbed = "plant"\nextends = "paper"\nname = "named"\n')
    assert testbeds.load_scenario(path) == load_scenario(path)
    assert testbeds.of(load_scenario(path)).name == "plant" == load_scenario(path).testbed
    path.write_text('testbed = "taxi"\nextends = "paper"\n')
    with pytest.raises(ScenarioError):
        load_scenario(path)
