"""``fms-bench suite``: learners trained then frozen on held-out seeds beside the rules, the
leaderboard files, a plugin on the board by being registered, refused scenarios listed."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from dispatchers import registry
from fms_bench.cli import main
from reports.leaderboard import leaderboard_markdown, read_runs_csv

QUICK = ["--seeds", "2", "--horizon", "1500", "--train-horizon", "1500", "--workers", "1"]


def _summary(root: Path, scenario: str, dispatcher: str, seed: int) -> dict[str, object]:
    return json.loads((root / scenario / dispatcher / f"seed-{seed}" / "summary.json").read_text())


def test_suite_trains_then_evaluates_frozen_and_writes_the_leaderboard(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s"
    argv = ["suite", "--scenario", "paper-slow", "--dispatcher", "nsf", "--dispatcher", "random"]
    argv += ["--dispatcher", "single-hrl", *QUICK, "--out", str(out), "--quiet", "--no-report"]
    assert main(argv) == 0
    for seed in (1, 2):
        assert (out / "train/paper-slow/single-hrl-v0" / f"seed-{seed}" / "policy.npz").is_file()
    assert not (out / "train/paper-slow/nsf-v0").exists()  # rules do not train
    frozen = _summary(out / "eval", "paper-slow", "single-hrl-v0", 1002)
    assert frozen["evaluation"] is True
    assert str(frozen["load_policy"]).endswith("train/paper-slow/single-hrl-v0/seed-2/policy.npz")
    rule = _summary(out / "eval", "paper-slow", "nsf-v0", 1001)
    assert rule["dispatcher_family"] == "rule" and rule["evaluation"] is False
    rows = read_runs_csv(out / "leaderboard-runs.csv")
    assert sorted((r["dispatcher"], r["seed"]) for r in rows) == [
        (d, str(s)) for d in ("nsf-v0", "random-v0", "single-hrl-v0") for s in (1001, 1002)
    ]
    nsf = [r for r in rows if r["dispatcher"] == "nsf-v0"]
    assert [float(r["score"]) for r in nsf] == [
        _summary(out / "eval", "paper-slow", "nsf-v0", s)["score"] for s in (1001, 1002)
    ]
    assert {r["bound"] for r in rows} == {repr(rule["bound_mix_full_fleet_per_min"])}
    table = (out / "leaderboard.md").read_text()
    assert table == leaderboard_markdown(rows)
    assert table in capsys.readouterr().out
    assert "`nsf-v0` ★" in table and "`single-hrl-v0` (learner)" in table


def test_a_registered_plugin_is_on_the_leaderboard_and_a_refusal_is_listed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, test_plugins: list[str]
) -> None:
    # The suite's default is every registered dispatcher: keep a few, and the test plugins'
    # tiny learner as the installed plugin.
    kept = {"nsf-v0", "random-v0", "no-zones-v0", "tiny-learner-v0"}
    monkeypatch.setattr(
        registry, "_registry", {k: v for k, v in registry._registry.items() if k in kept}
    )
    out = tmp_path / "s"
    argv = ["suite", "--scenario", "paper-slow", "--scenario", "plant8-zones", *QUICK]
    assert main([*argv, "--out", str(out), "--quiet", "--no-report"]) == 0
    rows = read_runs_csv(out / "leaderboard-runs.csv")
    plugin = [r for r in rows if r["dispatcher"] == "tiny-learner-v0"]
    assert {r["family"] for r in plugin} == {"plugin"} and len(plugin) == 4
    refused = [r for r in rows if r["status"] == "refused"]
    assert [(r["scenario"], r["dispatcher"]) for r in refused] == [("plant8-zones", "no-zones-v0")]
    assert not (out / "eval/plant8-zones/no-zones-v0").exists()
    table = (out / "leaderboard.md").read_text()
    assert "`tiny-learner-v0` (plugin)" in table
    assert (
        "Not ranked: `no-zones-v0`: refuses this scenario: ValueError: no-zones cannot drive a "
        "plant under zone control" in table
    )


def test_suite_refuses_an_out_that_holds_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s"
    argv = ["suite", "--scenario", "paper-slow", "--dispatcher", "nsf", *QUICK, "--out", str(out)]
    assert main([*argv, "--quiet", "--no-report"]) == 0
    capsys.readouterr()
    assert main([*argv, "--quiet", "--no-report"]) == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: --out {out} already holds results; add --resume to complete that "
        "suite, or choose another --out\n"
    )
    assert main([*argv, "--quiet", "--no-report", "--resume"]) == 0


@pytest.mark.slow
def test_the_quick_suite_finishes_in_a_few_minutes(tmp_path: Path) -> None:
    import time

    start = time.perf_counter()
    assert (
        main(["suite", "--quick", "--out", str(tmp_path / "q"), "--quiet", "--workers", "2"]) == 0
    )
    assert time.perf_counter() - start < 300.0
    rows = read_runs_csv(tmp_path / "q" / "leaderboard-runs.csv")
    assert {row["scenario"] for row in rows} == {
        "paper-breakdowns",
        "paper-fleet",
        "paper-rush",
        "plant8",
        "plant8-zones",
    }


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            ["--dispatcher", "nsff"],
            "fms-bench: error: unknown dispatcher 'nsff'; did you mean 'nsf'?",
        ),
        (
            ["--dispatcher", "nsf", "--set", "fcfs:min_gain=2"],
            "fms-bench: error: --set 'fcfs:min_gain=2': dispatcher 'fcfs' is not in this sweep "
            "(nsf-v0)",
        ),
        (
            ["--dispatcher", "mod-sttf", "--set", "min_gain=0"],
            "fms-bench: error: dispatcher mod-sttf-v0 rejected its settings (min_gain=0): "
            "min_gain must be an integer >= 1 (got 0)",
        ),
    ],
)
def test_suite_mistakes_exit_2_with_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    out = tmp_path / "s"
    argv = ["suite", "--scenario", "paper-slow", *QUICK, "--out", str(out), "--quiet", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1
    assert not out.exists()


def test_a_dispatcher_of_another_testbed_is_refused_by_name() -> None:
    from fms.scenario import load_scenario
    from fms_bench.runner import DispatcherRecipe
    from fms_bench.suite import refusals

    class OtherTestbed:
        testbed = "taxi"

    class Recipe(DispatcherRecipe):
        def build(self) -> Any:
            return OtherTestbed()

    other = Recipe(id="other-v0", entry_point="unused:Unused")
    nsf = DispatcherRecipe.resolve("nsf")
    refused = refusals([load_scenario("paper-fleet")], [other, nsf])
    assert refused == {
        ("paper-fleet", "other-v0"): "it runs on testbed 'taxi', this scenario is of 'plant'"
    }


def test_the_default_suite_leaves_out_other_testbeds_controllers() -> None:
    # Every registered dispatcher is on the leaderboard, but the taxi's and the trash task's
    # rules drive other testbeds: the plant's suite would refuse them in every run.
    import argparse

    from fms_bench.cli.commands.suite import _suite_recipes

    args = argparse.Namespace(dispatcher=None, config=[], settings=[])
    recipes, _ = _suite_recipes(args)
    ids = {recipe.id for recipe in recipes}
    assert "nsf-v0" in ids and "coop-hrl-v0" in ids
    assert not ids & {"nearest-passenger-v0", "nearest-can-v0"}
