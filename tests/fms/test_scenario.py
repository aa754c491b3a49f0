"""Tests for fms.scenario: defaults, built-ins, the TOML loader's rules and round trips."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest

import fms
from fms.layout import load_layout
from fms.metrics import ceiling
from fms.scenario import (
    AgvConfig,
    ArrivalConfig,
    MachineConfig,
    MetricsConfig,
    RewardConfig,
    Scenario,
    ScenarioError,
    builtin_scenarios,
    check_layout,
    load_scenario,
    replace_in,
    scenario_from_dict,
    scenario_to_dict,
    scenario_to_toml,
)


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- defaults


def test_defaults_are_the_paper_values() -> None:
    s = Scenario()
    assert s.name == "paper"
    assert s.layout == "paper"
    assert s.n_types == 4
    assert s.arrivals.interarrival_mean_s == 4.0
    assert s.arrivals.interarrival_variance_s2 == 1.0
    assert s.arrivals.part_mix == (0.20, 0.28, 0.22, 0.30)
    assert s.arrivals.warehouse_capacity == math.inf
    low, high = s.arrivals.interarrival_bounds
    assert low == pytest.approx(4 - math.sqrt(3))
    assert high == pytest.approx(4 + math.sqrt(3))
    assert s.machines == MachineConfig(
        assembly_mean_s=(15.0, 24.0, 24.0, 30.0),
        assembly_sd_s=2.0,
        input_capacity=3,
        output_capacity=3,
    )
    assert s.agvs.count == 4
    assert s.agvs.start == ("x100y60", "x100y70", "x100y80", "x100y90")
    assert (s.agvs.primitive_mean_s, s.agvs.primitive_sd_s) == (0.001, 0.00005)
    assert (s.agvs.idle_mean_s, s.agvs.idle_sd_s) == (1.0, 0.1)
    assert s.agvs.min_duration_s == 1e-6
    assert s.agvs.zone_control is False
    assert s.reward == RewardConfig(success=20.0, failure=-5.0, step=-1.0)
    assert s.metrics == MetricsConfig(warmup_s=1000.0, window_s=600.0)


def test_configs_are_frozen_and_keyword_only() -> None:
    s = Scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "x"  # type: ignore[misc]
    with pytest.raises(TypeError):
        AgvConfig(4)  # type: ignore[call-arg]
    assert hash(s) == hash(Scenario())


def test_direct_construction_normalises_types() -> None:
    mix: Any = [0.5, 0.5]  # a list, as TOML gives it
    a = ArrivalConfig(interarrival_mean_s=4, part_mix=mix, warehouse_capacity=5.0)
    assert isinstance(a.interarrival_mean_s, float)
    assert a.part_mix == (0.5, 0.5)
    assert a.warehouse_capacity == 5 and isinstance(a.warehouse_capacity, int)


def test_direct_construction_is_validated() -> None:
    with pytest.raises(ScenarioError, match=r"machines\.input_capacity must be an integer >= 1"):
        MachineConfig(input_capacity=0)
    with pytest.raises(ScenarioError, match=r"machines\.assembly_mean_s must have one entry"):
        Scenario(machines=MachineConfig(assembly_mean_s=(1.0, 2.0)))


# --------------------------------------------------------------------------- built-ins


def test_builtin_names() -> None:
    assert builtin_scenarios() == [
        "paper",
        "paper-breakdowns",
        "paper-cap1",
        "paper-fleet",
        "paper-rush",
        "paper-slow",
        "paper-slow-6agv",
        "paper-slow-zones",
        "plant8",
        "plant8-zones",
    ]


def test_paper_builtin_is_the_defaults() -> None:
    s = load_scenario("paper")
    assert s.name == "paper"
    assert "Table 1" in s.description
    assert dataclasses.replace(s, description="") == Scenario()


def test_paper_slow_builtin() -> None:
    s = load_scenario("paper-slow")
    paper = load_scenario("paper")
    assert s.name == "paper-slow"
    assert "Figure 7" in s.description
    assert s.agvs.primitive_mean_s == 2.0
    assert s.agvs == dataclasses.replace(paper.agvs, primitive_mean_s=2.0)
    assert dataclasses.replace(s, name="paper", description="", agvs=paper.agvs) == Scenario()


def test_paper_slow_zones_builtin() -> None:
    s = load_scenario("paper-slow-zones")
    slow = load_scenario("paper-slow")
    assert s.name == "paper-slow-zones" and not s.suite
    assert s.agvs == dataclasses.replace(slow.agvs, zone_control=True)
    assert (
        dataclasses.replace(s, name="paper-slow", description=slow.description, agvs=slow.agvs)
        == slow
    )


def test_paper_slow_6agv_builtin_needs_the_fleet_split_between_two_stations() -> None:
    s = load_scenario("paper-slow-6agv")
    slow = load_scenario("paper-slow")
    assert s.name == "paper-slow-6agv" and not s.suite
    assert s.agvs == dataclasses.replace(slow.agvs, count=6, start=())
    bound = ceiling(s, load_layout(s.layout))
    # M4's 2 per minute takes 2/60 x 132 = 4.4 AGVs; the other 1.6 serve M1 at 140 s each.
    assert bound.fleet_bound
    assert bound.per_min == pytest.approx(2.0 + 60 * (6 - 4.4) / 140)


def test_paper_cap1_builtin() -> None:
    s = load_scenario("paper-cap1")
    paper = load_scenario("paper")
    assert s.name == "paper-cap1"
    assert "Figure 8" in s.description
    assert (s.machines.input_capacity, s.machines.output_capacity) == (1, 1)
    assert s.machines.assembly_mean_s == paper.machines.assembly_mean_s
    assert (
        dataclasses.replace(s, name="paper", description="", machines=paper.machines) == Scenario()
    )


def test_unknown_builtin_suggests_closest() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-slw")
    message = str(info.value)
    assert "did you mean 'paper-slow'?" in message
    assert "built-ins: paper, paper-breakdowns, paper-cap1, paper-fleet, paper-rush" in message


# --------------------------------------------------------------------------- the loader's rules


def test_file_sets_a_subset_and_the_rest_defaults(tmp_path: Path) -> None:
    path = write(tmp_path, 'name = "two"\n[agvs]\ncount = 2\nstart = ["a", "b"]\n')
    s = load_scenario(path)
    assert s.agvs.count == 2 and s.agvs.start == ("a", "b")
    assert s.agvs.idle_mean_s == 1.0
    assert dataclasses.replace(s, name="paper", agvs=AgvConfig()) == Scenario()
    assert load_scenario(str(path)) == s


def test_misspelt_top_level_key(tmp_path: Path) -> None:
    path = write(tmp_path, 'nmae = "x"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: nmae: unknown key")
    assert "did you mean 'name'?" in message
    assert info.value.key == "nmae"


def test_misspelt_table_name(tmp_path: Path) -> None:
    path = write(tmp_path, "[agv]\ncount = 2\n")
    with pytest.raises(ScenarioError, match=r"agv: unknown key; did you mean 'agvs'\?"):
        load_scenario(path)


def test_misspelt_nested_key(tmp_path: Path) -> None:
    path = write(tmp_path, "[agvs]\ncuont = 2\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message
    assert "agvs.cuont: unknown key; did you mean 'count'?" in message
    assert "allowed: count, start," in message
    assert info.value.key == "agvs.cuont"


def test_part_mix_must_sum_to_one(tmp_path: Path) -> None:
    path = write(tmp_path, "[arrivals]\npart_mix = [0.2, 0.28, 0.22, 0.25]\n", "mix.toml")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: arrivals.part_mix must sum to 1 (got 0.95)"
    assert info.value.key == "arrivals.part_mix"


def test_part_mix_entries_non_negative() -> None:
    with pytest.raises(ScenarioError, match=r"arrivals\.part_mix\[1\] must be a probability"):
        scenario_from_dict({"arrivals": {"part_mix": [1.2, -0.2, 0.0, 0.0]}})


def test_part_mix_length_must_match_machines() -> None:
    with pytest.raises(ScenarioError, match=r"machines\.assembly_mean_s must have one entry"):
        scenario_from_dict({"arrivals": {"part_mix": [0.5, 0.5]}})
    s = scenario_from_dict(
        {"arrivals": {"part_mix": [0.5, 0.5]}, "machines": {"assembly_mean_s": [10, 20]}}
    )
    assert s.n_types == 2
    assert s.machines.assembly_mean_s == (10.0, 20.0)


@pytest.mark.parametrize(
    ("table", "key", "value"),
    [
        ("agvs", "primitive_mean_s", -0.001),
        ("agvs", "idle_mean_s", 0.0),
        ("agvs", "min_duration_s", 0.0),
        ("agvs", "idle_sd_s", -0.1),
        ("machines", "assembly_sd_s", -2.0),
        ("arrivals", "interarrival_mean_s", -4.0),
        ("metrics", "warmup_s", -1.0),
        ("metrics", "window_s", 0.0),
    ],
)
def test_bad_times(table: str, key: str, value: float) -> None:
    with pytest.raises(ScenarioError, match=rf"^<dict>: {table}\.{key} must be a finite") as info:
        scenario_from_dict({table: {key: value}})
    assert info.value.key == f"{table}.{key}"


def test_negative_assembly_time_names_the_index() -> None:
    with pytest.raises(ScenarioError, match=r"machines\.assembly_mean_s\[2\] must be a finite"):
        scenario_from_dict({"machines": {"assembly_mean_s": [15, 24, -24, 30]}})


def test_interarrival_lower_bound_must_be_positive() -> None:
    with pytest.raises(ScenarioError, match=r"arrivals\.interarrival_variance_s2 is too large"):
        scenario_from_dict({"arrivals": {"interarrival_variance_s2": 6.0}})


@pytest.mark.parametrize("key", ["input_capacity", "output_capacity"])
def test_capacity_zero(key: str) -> None:
    with pytest.raises(ScenarioError, match=rf"machines\.{key} must be an integer >= 1 \(got 0\)"):
        scenario_from_dict({"machines": {key: 0}})


@pytest.mark.parametrize("value", [0, 2.5, -math.inf])
def test_bad_warehouse_capacity(value: float) -> None:
    with pytest.raises(ScenarioError, match=r"arrivals\.warehouse_capacity must be inf"):
        scenario_from_dict({"arrivals": {"warehouse_capacity": value}})


def test_finite_warehouse_capacity(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, "[arrivals]\nwarehouse_capacity = 10\n"))
    assert s.arrivals.warehouse_capacity == 10
    assert load_scenario(write(tmp_path, scenario_to_toml(s), "out.toml")) == s


def test_bool_where_int_expected(tmp_path: Path) -> None:
    path = write(tmp_path, "[agvs]\ncount = true\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: agvs.count must be an integer (got bool True)"


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ({"agvs": {"count": 2.0}}, r"agvs\.count must be an integer \(got float 2\.0\)"),
        ({"agvs": {"zone_control": 1}}, r"agvs\.zone_control must be a boolean"),
        ({"agvs": {"idle_mean_s": "1"}}, r"agvs\.idle_mean_s must be a number \(got str '1'\)"),
        ({"agvs": {"idle_mean_s": True}}, r"agvs\.idle_mean_s must be a number \(got bool"),
        ({"agvs": {"start": "x100y60"}}, r"agvs\.start must be an array of strings"),
        ({"agvs": {"start": ["a", 2, "c", "d"]}}, r"agvs\.start\[1\] must be a string"),
        ({"name": 3}, r"name must be a string \(got int 3\)"),
        ({"agvs": 4}, r"agvs must be a table \(got int 4\)"),
    ],
)
def test_wrong_types(data: dict[str, object], expected: str) -> None:
    with pytest.raises(ScenarioError, match=expected):
        scenario_from_dict(data)


def test_int_accepted_where_float_expected() -> None:
    s = scenario_from_dict({"agvs": {"primitive_mean_s": 2}})
    assert s.agvs.primitive_mean_s == 2.0 and isinstance(s.agvs.primitive_mean_s, float)


def test_start_length_must_match_count() -> None:
    with pytest.raises(ScenarioError, match=r"agvs\.start must list one node per AGV"):
        scenario_from_dict({"agvs": {"count": 2}})
    assert scenario_from_dict({"agvs": {"count": 2, "start": []}}).agvs.start == ()


def test_zone_control_rejects_shared_start() -> None:
    start = ["x100y60", "x100y60"]
    assert scenario_from_dict({"agvs": {"count": 2, "start": start}}).agvs.count == 2
    with pytest.raises(ScenarioError, match=r"agvs\.start puts two AGVs on node 'x100y60'"):
        scenario_from_dict({"agvs": {"count": 2, "start": start, "zone_control": True}})


def test_bad_toml_syntax_names_the_file(tmp_path: Path) -> None:
    path = write(tmp_path, "[agvs\ncount = 2\n", "broken.toml")
    with pytest.raises(ScenarioError, match="not valid TOML") as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: not valid TOML: ")
    assert "line 1" in str(info.value)


def test_missing_file_names_the_path(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ScenarioError, match="no such file") as info:
        load_scenario(str(path))
    assert str(info.value) == f"{path}: no such file"


# --------------------------------------------------------------------------- extends


def test_extends_builtin_merges_tables_key_by_key(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        'extends = "paper-slow"\nname = "mine"\n[agvs]\nidle_mean_s = 3.0\n'
        "[machines]\ninput_capacity = 2\n",
    )
    s = load_scenario(path)
    slow = load_scenario("paper-slow")
    assert s.name == "mine"
    assert s.description == slow.description  # inherited
    assert s.agvs == dataclasses.replace(slow.agvs, idle_mean_s=3.0)  # merged, not replaced
    assert s.machines == dataclasses.replace(slow.machines, input_capacity=2)


def test_extends_relative_path(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    write(tmp_path, 'name = "base"\n[agvs]\ncount = 1\nstart = ["a"]\n', "base.toml")
    path = write(tmp_path, 'extends = "../base.toml"\n[agvs]\nzone_control = true\n', "sub/c.toml")
    s = load_scenario(path)
    assert s.name == "base"
    assert s.agvs == AgvConfig(count=1, start=("a",), zone_control=True)


def test_extends_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"extends: unknown built-in scenario 'papr'"):
        load_scenario(write(tmp_path, 'extends = "papr"\n'))
    write(tmp_path, 'extends = "b.toml"\n', "a.toml")
    write(tmp_path, 'extends = "a.toml"\n', "b.toml")
    with pytest.raises(ScenarioError, match="extends cycle"):
        load_scenario(tmp_path / "a.toml")
    with pytest.raises(ScenarioError, match=r"missing\.toml: no such file$"):
        load_scenario(write(tmp_path, 'extends = "missing.toml"\n'))


def test_typo_in_extended_file_names_that_file(tmp_path: Path) -> None:
    base = write(tmp_path, "[metrics]\nwarmup = 5\n", "base.toml")
    with pytest.raises(ScenarioError, match=r"metrics\.warmup: unknown key") as info:
        load_scenario(write(tmp_path, 'extends = "base.toml"\n'))
    assert str(info.value).startswith(f"{base}: ")


def test_extends_in_a_dict() -> None:
    s = scenario_from_dict({"extends": "paper-cap1", "agvs": {"count": 1, "start": ["x100y60"]}})
    assert s.name == "paper-cap1"
    assert s.machines.input_capacity == 1
    assert s.agvs.count == 1


def test_relative_layout_path_resolves_against_the_file(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, 'layout = "layouts/small.toml"\n'))
    assert s.layout == str((tmp_path / "layouts" / "small.toml").resolve())
    assert load_scenario(write(tmp_path, 'layout = "paper"\n')).layout == "paper"
    # from a dict nothing is resolved, so a dict round trip keeps a relative path
    assert scenario_from_dict({"layout": "layouts/small.toml"}).layout == "layouts/small.toml"


# --------------------------------------------------------------------------- round trips


def test_dict_round_trip() -> None:
    for name in builtin_scenarios():
        s = load_scenario(name)
        d = scenario_to_dict(s)
        assert d["arrivals"]["warehouse_capacity"] == math.inf
        assert isinstance(d["agvs"]["start"], list)
        assert scenario_from_dict(d) == s


def test_toml_round_trip(tmp_path: Path) -> None:
    for name in builtin_scenarios():
        s = load_scenario(name)
        text = scenario_to_toml(s)
        assert "warehouse_capacity = inf" in text
        assert load_scenario(write(tmp_path, text, f"{name}-out.toml")) == s


def test_toml_round_trip_of_a_modified_scenario(tmp_path: Path) -> None:
    s = replace_in(
        Scenario(),
        **{
            "description": 'quotes " and\nnewlines',
            "agvs.count": 2,
            "agvs.start": (),
            "agvs.zone_control": True,
            "arrivals.warehouse_capacity": 7,
            "reward.step": -0.5,
        },
    )
    assert load_scenario(write(tmp_path, scenario_to_toml(s))) == s


# --------------------------------------------------------------------------- replace_in


def test_replace_in() -> None:
    s = load_scenario("paper-cap1")
    one = replace_in(s, **{"agvs.count": 1, "agvs.start": ("x100y60",), "name": "cap1-single"})
    assert one.agvs.count == 1 and one.agvs.start == ("x100y60",)
    assert one.name == "cap1-single"
    assert one.machines == s.machines
    assert s.agvs.count == 4  # the original is untouched
    assert replace_in(s) == s


def test_replace_in_whole_tables() -> None:
    s = Scenario()
    machines = MachineConfig(input_capacity=1, output_capacity=1)
    assert replace_in(s, machines=machines).machines == machines
    assert replace_in(s, reward={"step": 0}).reward == RewardConfig(step=0.0)
    with pytest.raises(ScenarioError, match=r"agvs must be a AgvConfig or a mapping"):
        replace_in(s, agvs=3)


def test_replace_in_validates() -> None:
    with pytest.raises(ScenarioError, match=r"^replace_in: agvs\.start must list one node"):
        replace_in(Scenario(), **{"agvs.count": 1})
    with pytest.raises(ScenarioError, match=r"machines\.input_capacity must be an integer >= 1"):
        replace_in(Scenario(), **{"machines.input_capacity": 0})


def test_replace_in_unknown_keys() -> None:
    with pytest.raises(ScenarioError, match=r"agvs\.cuont: unknown key; did you mean 'count'\?"):
        replace_in(Scenario(), **{"agvs.cuont": 1})
    with pytest.raises(ScenarioError, match=r"agv: unknown key; did you mean 'agvs'\?"):
        replace_in(Scenario(), **{"agv.count": 1})
    with pytest.raises(ScenarioError, match=r"name\.x: name is not a table"):
        replace_in(Scenario(), **{"name.x": 1})


# --------------------------------------------------------------------------- scenario on its layout


def test_check_layout_names_a_start_node_that_is_not_in_the_layout(user_plant: Any) -> None:
    scenario = load_scenario(
        user_plant.write_scenario(
            "bad-start.toml",
            'extends = "user-plant.toml"\n[agvs]\nstart = ["x0y10", "x0y11"]\n',
        )
    )
    with pytest.raises(ScenarioError) as info:
        check_layout(scenario, load_layout(scenario.layout), source="bad-start.toml")
    assert info.value.key == "agvs.start"
    assert str(info.value) == (
        "bad-start.toml: agvs.start[1] is 'x0y11', which is not a node of layout 'user-ring' "
        f"({user_plant.layout.resolve()}); did you mean 'x0y10'?"
    )


def test_check_layout_refuses_part_types_that_do_not_match_the_machines(user_plant: Any) -> None:
    two = load_scenario(
        user_plant.write_scenario(
            "two.toml",
            'extends = "user-plant.toml"\n[arrivals]\npart_mix = [0.5, 0.5]\n'
            "[machines]\nassembly_mean_s = [20.0, 20.0]\n",
        )
    )
    with pytest.raises(ScenarioError, match=r"^two\.toml: arrivals\.part_mix has 2 part types "):
        check_layout(two, load_layout(two.layout), source="two.toml")
    with pytest.raises(ScenarioError, match="has 3 machines") as info:
        check_layout(two, load_layout(two.layout))
    assert info.value.key == "arrivals.part_mix"


def test_check_layout_refuses_more_agvs_than_default_start_locations(user_plant: Any) -> None:
    crowd = load_scenario(
        user_plant.write_scenario("crowd.toml", 'extends = "user-plant.toml"\n[agvs]\ncount = 35\n')
    )
    with pytest.raises(
        ScenarioError, match=r"agvs\.count = 35 AGVs do not fit on the 34 locations"
    ):
        check_layout(crowd, load_layout(crowd.layout))
    check_layout(replace_in(crowd, **{"agvs.count": 34}), load_layout(crowd.layout))


def test_an_inherited_start_names_where_it_came_from(tmp_path: Path) -> None:
    path = write(tmp_path, 'extends = "paper"\n[agvs]\ncount = 3\n', "three.toml")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: agvs.start must list one node per AGV: 3 for agvs.count")
    paper = Path(fms.__file__).parent / "data" / "scenarios" / "paper.toml"
    assert message.endswith(
        f"(got 4); agvs.start is not set in this scenario: its value comes from {paper}"
    )
    bare = write(tmp_path, "[agvs]\ncount = 3\n", "bare.toml")
    with pytest.raises(
        ScenarioError, match=r"comes from the built-in defaults \(the paper's plant\)$"
    ):
        load_scenario(bare)
    # Written in the file itself, the message is the plain rule.
    own = write(tmp_path, '[agvs]\ncount = 3\nstart = ["x100y60"]\n', "own.toml")
    with pytest.raises(ScenarioError, match=r"\(got 1\)$"):
        load_scenario(own)


def test_another_layout_without_starts_takes_the_layouts_default_starts(user_plant: Any) -> None:
    path = user_plant.write_scenario(
        "on-ring.toml",
        'extends = "paper"\nname = "on-ring"\nlayout = "user-layout.toml"\n'
        "[arrivals]\npart_mix = [0.3, 0.3, 0.4]\n"
        "[machines]\nassembly_mean_s = [20.0, 20.0, 20.0]\n",
    )
    scenario = load_scenario(path)
    assert scenario.agvs.count == 4 and scenario.agvs.start == ()
    check_layout(scenario, load_layout(scenario.layout))
    # The same layout as the base keeps the base's starts; starts written with it are kept.
    same = write(user_plant.folder, 'extends = "paper"\nlayout = "paper"\n', "same.toml")
    assert load_scenario(same).agvs.start == Scenario().agvs.start
    kept = user_plant.write_scenario(
        "kept.toml",
        'extends = "on-ring.toml"\n[agvs]\ncount = 1\nstart = ["x0y10"]\n',
    )
    assert load_scenario(kept).agvs.start == ("x0y10",)
    from_dict = scenario_from_dict(
        {
            "layout": str(user_plant.layout),
            "arrivals": {"part_mix": [0.3, 0.3, 0.4]},
            "machines": {"assembly_mean_s": [20.0, 20.0, 20.0]},
        }
    )
    assert from_dict.agvs.start == ()


def test_a_wrong_agvs_type_is_still_reported_when_the_layout_changes(tmp_path: Path) -> None:
    path = write(tmp_path, 'extends = "paper"\nlayout = "other.toml"\nagvs = 3\n', "typed.toml")
    with pytest.raises(ScenarioError, match=r"typed\.toml: agvs must be a table \(got int 3\)"):
        load_scenario(path)


def test_suite_and_score_are_typed_fields() -> None:
    assert Scenario().suite is False
    assert Scenario().metrics.score == "throughput"
    with pytest.raises(
        ScenarioError,
        match=r"metrics\.score must be one of 'throughput', "
        r"'flow_time' \(got 'speed'\)",
    ):
        scenario_from_dict({"metrics": {"score": "speed"}})
    with pytest.raises(ScenarioError, match=r"suite must be a boolean"):
        scenario_from_dict({"suite": 1})


def test_suite_scenarios_are_the_builtins_marked_suite() -> None:
    from fms.scenario import suite_scenarios

    names = suite_scenarios()
    assert set(names) <= set(builtin_scenarios())
    assert all(load_scenario(name).suite for name in names)
    assert "paper" not in names
