"""Tests for fms_bench.experiments and fms_bench.reproduce's plan: the paper's experiments as
data, checked on loading, resolved into runs, and the testbeds not here yet listed."""

from __future__ import annotations

from pathlib import Path

import pytest

from fms_bench.experiments import (
    ExperimentError,
    builtin_experiments,
    load_experiments,
    parse_experiment,
    select,
)
from fms_bench.reproduce import plan, unique_specs

MINIMAL = {
    "title": "t",
    "claim": "c",
    "runs": [{"scenario": "paper", "dispatchers": ["fcfs", "nsf"]}],
    "tests": [{"kind": "greater", "a": "fcfs", "b": "nsf"}],
}


def test_every_builtin_experiment_loads_and_the_issue_s_list_is_there() -> None:
    names = [e.name for e in builtin_experiments()]
    assert names == [
        "counts-agv",
        "counts-taxi",
        "counts-trash",
        "fig03-trash",
        "fig06-coop-fast",
        "fig07-coop-slow",
        "fig07b-coop-split-fleet",
        "fig08-flat-cap1",
        "fig09-coop-vs-rules",
        "fig09-coop-vs-rules-claim",
        "fig09-coop-vs-rules-no-room-check",
        "fig09-coop-vs-rules-no-room-check-claim",
        "fig10-coop-nav",
        "fig13-taxi-four",
        "fig13-taxi-four-per-station",
        "fig15-taxi-rates",
        "fig15-taxi-rates-per-station",
        "fig16-taxi-costs",
        "fig16-taxi-costs-per-station",
        "rules-no-room-check",
        "rules-no-room-check-claim",
    ]
    for experiment in builtin_experiments():
        assert experiment.claim and experiment.title
        assert experiment.tests or experiment.counts, experiment.name


def test_defaults_full_and_quick() -> None:
    e = parse_experiment("x", MINIMAL, source="x.toml")
    assert (e.horizon(quick=False), e.n_seeds(quick=False)) == (30_000.0, 5)
    assert (e.horizon(quick=True), e.n_seeds(quick=True)) == (3_000.0, 3)
    assert e.n_seeds(quick=True, override=7) == 7
    check = e.tests[0]
    assert (check.scenario, check.metric, check.over, check.share) == (
        "paper",
        "throughput_per_min",
        "last",
        0.1,
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"horizon": 5},
            "x.toml: horizon: unknown key; did you mean 'horizon_s'? allowed: claim, context, "
            "counts, figure, horizon_s, "
            "note, quick_horizon_s, quick_seeds, runs, section, seeds, testbed, tests, title",
        ),
        ({"seeds": "5"}, "x.toml: key 'seeds' must be a int, not '5'"),
        ({"context": [""]}, "x.toml: key 'context' must list time-series column names"),
        ({"testbed": "my robots"}, "x.toml: key 'testbed' is 'my robots'; a testbed's name"),
        (
            {"tests": [{"kind": "bigger", "a": "fcfs", "b": "nsf"}]},
            "x.toml: tests[0]: key 'kind' is 'bigger'; allowed: greater, lower, not-greater, value",
        ),
        (
            {"tests": [{"kind": "greater", "a": "fcfs", "b": "hqf"}]},
            "x.toml: tests[0]: 'hqf' is not run on scenario 'paper' by any [[runs]] group",
        ),
        (
            {"tests": [{"kind": "value", "a": "fcfs"}]},
            "x.toml: tests[0]: a value test needs key 'paper'",
        ),
        (
            {"runs": [{"scenario": "paper", "dispatchers": ["fcfs"], "settings": {"a": 1}}]},
            "x.toml: runs[0]: key 'variant' is required with 'settings'",
        ),
    ],
)
def test_a_wrong_definition_is_refused_naming_file_and_key(
    change: dict[str, object], message: str
) -> None:
    with pytest.raises(ExperimentError) as info:
        parse_experiment("x", {**MINIMAL, **change}, source="x.toml")
    assert str(info.value) == message


def test_only_names_an_experiment() -> None:
    experiments = builtin_experiments()
    assert [e.name for e in select(experiments, ["counts-agv"])] == ["counts-agv"]
    with pytest.raises(ExperimentError, match=r"^--only fig99: no such experiment; there are: "):
        select(experiments, ["fig99"])


def test_the_plan_runs_every_builtin_experiment() -> None:
    planned = {p.experiment.name: p for p in plan(builtin_experiments(), quick=True)}
    for name, entry in planned.items():
        assert entry.runnable, (name, entry.reason)
        assert entry.specs or entry.counts, name
    units = {r["scenario"]: r["horizon_unit"] for e in planned.values() for r in e.runs}
    assert (units["paper"], units["taxi-rate5"], units["trash"]) == ("s", "steps", "steps")
    fig9 = planned["fig09-coop-vs-rules"]
    assert [r["dispatcher"] for r in fig9.runs] == [
        "coop-hrl-v0",
        "fcfs-v0",
        "hqf-v0",
        "nsf-v0",
        "mroqs-v0",
    ]
    assert {r["root"] for r in fig9.runs} == {"runs/default-3000s"}
    assert len(fig9.specs) == 5 * 3
    rules = planned["rules-no-room-check"]
    assert {r["root"] for r in rules.runs} == {"runs/default-3000s", "runs/no-room-check-3000s"}
    # Figure 9's rule runs are the open question's default runs: each is run once.
    by_root = unique_specs(list(planned.values()))
    keys = [(s.scenario.name, s.recipe.id, s.seed) for s in by_root["runs/default-3000s"]]
    assert len(keys) == len(set(keys))
    assert ("paper", "fcfs-v0", 3) in keys
    # Figure 9 under each room and age reading shares the rules' runs with the open question's
    # experiments, and the learner's with Figure 9's.
    for variant in ("no-room-check", "claim", "no-room-check-claim"):
        runs = planned[f"fig09-coop-vs-rules-{variant}"].runs
        assert {r["root"] for r in runs} == {"runs/default-3000s", f"runs/{variant}-3000s"}
    assert {r["root"] for r in planned["rules-no-room-check-claim"].runs} == {
        "runs/claim-3000s",
        "runs/no-room-check-claim-3000s",
    }
    keys = [(s.scenario.name, s.recipe.id, s.seed) for s in by_root["runs/claim-3000s"]]
    assert len(keys) == len(set(keys)) == 4 * 3
    # The taxi experiments under both readings, with the rule that runs on the taxi only.
    taxi = planned["fig15-taxi-rates-per-station"]
    assert {r["scenario"] for r in taxi.runs} == {
        f"taxi-rate{rate}-per-station" for rate in (5, 10, 20)
    }
    assert "nearest-passenger-v0" in {r["dispatcher"] for r in taxi.runs}


def test_the_agv_counts_are_the_learners() -> None:
    (entry,) = plan(select(builtin_experiments(), ["counts-agv"]), quick=False)
    assert [(c["name"], c["paper"], c["ours"]) for c in entry.counts] == [
        ("flat state space", 943_718_400, 943_718_400),
        ("navigation subtask values", 100, 400),
        ("DMi states", 7_200, 7_200),
        ("DAi states", 3_600, 3_600),
    ]


def test_the_taxi_and_trash_counts_are_the_learners() -> None:
    taxi, trash = plan(select(builtin_experiments(), ["counts-taxi", "counts-trash"]), quick=False)
    assert [(c["name"], c["paper"], c["ours"]) for c in taxi.counts] == [
        ("selfish HRL values per agent", 135_895, 5_370),
        ("Cooperative HRL values per agent", 729_815, 34_170),
        ("COM-Cooperative HRL values per agent", 934_615, 38_970),
        ("selfish HRL values per agent, root_state paper", 135_895, 188_070),
        ("Cooperative HRL values per agent, root_state paper", 729_815, 1_313_070),
        ("COM-Cooperative HRL values per agent, root_state paper", 934_615, 1_500_570),
        ("flat state space", 256_000_000, 125**2 * 5**4),
    ]
    assert {c["scenario"] for c in taxi.counts} == {"taxi-rate10"}
    assert [(c["name"], c["paper"], c["ours"]) for c in trash.counts] == [
        ("robot locations", 124, 124),
        ("single-agent states", 1_116, 1_116),
        ("two-robot flat states", 246_016, 246_016),
    ]


def test_an_experiment_on_a_testbed_not_installed_is_not_yet_runnable() -> None:
    data = {
        **MINIMAL,
        "testbed": "warehouse",
        "runs": [{"scenario": "warehouse-1", "dispatchers": ["fcfs", "nsf"]}],
    }
    (entry,) = plan([parse_experiment("w", data, source="w.toml")], quick=True)
    assert not entry.runnable
    assert entry.reason == (
        "the warehouse testbed is not here yet: this installation has plant, taxi, trash"
    )
    assert entry.runs == entry.specs == []


def test_a_scenario_an_installed_testbed_lacks_is_a_definition_error() -> None:
    data = {
        **MINIMAL,
        "testbed": "taxi",
        "runs": [{"scenario": "taxi-rate99", "dispatchers": ["fcfs", "nsf"]}],
    }
    with pytest.raises(ExperimentError, match=r"^experiment w: .*taxi-rate99"):
        plan([parse_experiment("w", data, source="w.toml")], quick=True)


def test_a_definitions_folder_loads_in_file_name_order(tmp_path: Path) -> None:
    (tmp_path / "b.toml").write_text('title = "b"\nclaim = "c"\n', encoding="utf-8")
    (tmp_path / "a.toml").write_text(
        'title = "a"\nclaim = "c"\ntestbed = "warehouse"\n', encoding="utf-8"
    )
    (tmp_path / "notes.txt").write_text("not a definition", encoding="utf-8")
    assert [(e.name, e.testbed) for e in load_experiments(tmp_path)] == [
        ("a", "warehouse"),
        ("b", "plant"),
    ]
    (tmp_path / "c.toml").write_text("title = ", encoding="utf-8")
    with pytest.raises(ExperimentError, match=rf"^{tmp_path / 'c.toml'}: Invalid value"):
        load_experiments(tmp_path)
    with pytest.raises(ExperimentError) as info:
        load_experiments(tmp_path / "none")
    assert str(info.value) == f"--experiments {tmp_path / 'none'}: No such file or directory"
    (tmp_path / "empty").mkdir()
    with pytest.raises(ExperimentError) as info:
        load_experiments(tmp_path / "empty")
    assert str(info.value) == (
        f"--experiments {tmp_path / 'empty'}: no experiment definition (*.toml) there"
    )


def test_two_experiments_may_not_share_a_run_folder_with_other_settings() -> None:
    one = parse_experiment("one", MINIMAL, source="one.toml")
    group = {"scenario": "paper", "dispatchers": ["fcfs"], "settings": {"check_room": False}}
    fine = {"title": "t", "claim": "c", "runs": [{**group, "variant": "v"}]}
    planned = plan([one, parse_experiment("fine", fine, source="fine.toml")], quick=True)
    assert sorted(unique_specs(planned)) == ["runs/default-3000s", "runs/v-3000s"]
    # A variant named "default" lands in the folder of the runs without settings.
    clash = {"title": "t", "claim": "c", "runs": [{**group, "variant": "default"}]}
    with pytest.raises(ExperimentError) as info:
        plan([one, parse_experiment("clash", clash, source="clash.toml")], quick=True)
    assert str(info.value) == (
        "experiments one and clash both run fcfs-v0 on paper in runs/default-3000s with other "
        "settings; give one of them a 'variant'"
    )


def test_an_agv_experiment_with_a_wrong_setting_is_a_definition_error() -> None:
    bad = {
        **MINIMAL,
        "runs": [
            {
                "scenario": "paper",
                "dispatchers": ["fcfs", "nsf"],
                "settings": {"check_rooms": False},
                "variant": "v",
            }
        ],
    }
    bad["tests"] = [{"kind": "greater", "a": "fcfs@v", "b": "nsf@v"}]
    with pytest.raises(
        ExperimentError,
        match=r"^experiment bad: dispatcher fcfs-v0: check_rooms: unknown key; did you mean "
        r"'check_room'\? allowed: check_room, request_age$",
    ):
        plan([parse_experiment("bad", bad, source="bad.toml")], quick=True)


def test_the_plan_records_the_command_without_the_output_path() -> None:
    from fms_bench.reproduce import without_out

    assert without_out(["fms-bench", "reproduce", "--out", "/x/y", "--quick"]) == [
        "fms-bench",
        "reproduce",
        "--out",
        "DIR",
        "--quick",
    ]
    assert without_out(["fms-bench", "reproduce", "--out=/x/y"]) == [
        "fms-bench",
        "reproduce",
        "--out=DIR",
    ]
