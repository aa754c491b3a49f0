"""The trash task through the one front door: run, report, policies, evaluate, refusals."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from testkit import one_line_exit_2 as _one_line_exit_2

from fms_bench.cli import main


def _summary(out: Path, dispatcher: str, seed: int = 1) -> dict[str, object]:
    path = out / "trash" / dispatcher / f"seed-{seed}" / "summary.json"
    return json.loads(path.read_text())  # type: ignore[no-any-return]

def test_a_run_writes_episodes_its_learning_curve_and_the_policy_figure(tmp_path: Path) -> None:
    out = tmp_path / "runs"
    argv = [
        "run", "--scenario", "trash", "--dispatcher", "coop-hrl", "--dispatcher",
        "nearest-can", "--seeds", "2", "--horizon", "6000", "--out", str(out),
        "--workers", "1", "--quiet",
    ]  # fmt: skip
    assert main(argv) == 0
    summary = _summary(out, "coop-hrl-v0")
    assert summary["steps"] == 6000 and summary["horizon_unit"] == "steps"
    assert isinstance(summary["episodes"], int) and summary["episodes"] >= 2
    assert isinstance(summary["mean_steps_per_episode"], float)
    routes = summary["routes"]
    assert isinstance(routes, dict) and len(routes["paths"]) == 2
    assert routes["paths"][0][0] == [6, 3] and routes["paths"][1][0] == [6, 7]  # the starts
    assert len(routes["plan"]["rooms"]) == 4 and len(routes["plan"]["marks"]) == 3
    stats = summary["dispatcher_stats"]
    assert isinstance(stats, dict) and stats["values_per_agent"] == 8984
    rule = _summary(out, "nearest-can-v0", 2)
    assert rule["mean_steps_per_episode"] == 38.0 and rule["paper_split_share"] == 1.0
    series = (out / "trash/coop-hrl-v0/seed-1/timeseries.csv").read_text().splitlines()
    assert series[0] == "t_steps,episode,steps,finished,behaviours,t1_robot,t2_robot"
    assert len(series) == 1 + summary["episodes"]  # type: ignore[operator]
    with (out / "results.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert {row["headline"] for row in rows} == {"mean_steps_per_episode"}
    report = (out / "report.md").read_text()
    assert "Testbed trash" in report
    assert "figures/trash-steps-per-episode.png" in report
    assert "figures/trash-routes.png" in report
    assert "served as in the drawn one: coop-hrl-v0: " in report
    assert (out / "figures" / "trash-routes.png").stat().st_size > 10_000


def test_the_default_horizon_is_the_trash_tasks(tmp_path: Path) -> None:
    out = tmp_path / "runs"
    argv = ["run", "--scenario", "trash", "--dispatcher", "nearest-can", "--out", str(out)]
    assert main([*argv, "--quiet", "--no-report"]) == 0
    summary = _summary(out, "nearest-can-v0")
    assert summary["horizon_s"] == 200_000.0
    assert summary["episodes"] == 200_000 // 38


def test_policies_train_and_evaluate_against_the_trash_tasks_rule(tmp_path: Path) -> None:
    train = tmp_path / "train"
    argv = [
        "train", "--scenario", "trash", "--dispatcher", "single-hrl", "--seeds", "1",
        "--horizon", "8000", "--out", str(train), "--workers", "1", "--no-report", "--quiet",
    ]  # fmt: skip
    assert main(argv) == 0
    assert (train / "trash/single-hrl-v0/seed-1/policy.npz").is_file()
    evaluate = tmp_path / "eval"
    argv = ["evaluate", str(train), "--out", str(evaluate), "--no-report", "--quiet"]
    assert main([*argv, "--workers", "1"]) == 0
    frozen = _summary(evaluate, "single-hrl-v0", 1001)
    assert frozen["evaluation"] is True and frozen["horizon_s"] == 8000.0
    assert (evaluate / "trash/nearest-can-v0/seed-1001/summary.json").is_file()


def test_a_users_mistakes_are_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["--seed", "1", "--horizon", "100", "--out", str(tmp_path / "x")]
    message = _one_line_exit_2(["run", "--scenario", "trash", "--dispatcher", "nsf", *base], capsys)
    assert message == (
        "dispatcher 'nsf-v0' does not run on the trash task (allowed: com-coop-hrl-v0, "
        "coop-hrl-v0, flat-q-v0, nearest-can-v0, selfish-hrl-v0, single-hrl-v0)"
    )
    message = _one_line_exit_2(
        ["run", "--scenario", "paper", "--dispatcher", "nearest-can", *base], capsys
    )
    assert message == (
        "dispatcher 'nearest-can-v0' does not run on the plant (testbed 'plant'); it is a "
        "controller of testbed 'trash'"
    )
    bad = tmp_path / "bad.toml"
    bad.write_text('extends = "trash"\nname = "bad"\n[robots]\ncapacity = 3\n')
    message = _one_line_exit_2(
        ["run", "--scenario", str(bad), "--dispatcher", "coop-hrl", *base], capsys
    )
    assert message == f"{bad}: robots.capacity must be 1 or 2 (got 3)"
    bad.write_text('extends = "trash"\n[robots]\nstart = [{x = 5, y = 5, heading = "N"}]\n')
    message = _one_line_exit_2(
        ["run", "--scenario", str(bad), "--dispatcher", "coop-hrl", *base], capsys
    )
    assert message == (
        f"{bad}: robots.start[0] is not a cell of the layout (got x = 5, y = 5; rooms and "
        "corridor: docs/trash.md section 1)"
    )
    bad.write_text('extends = "trash"\n[episode]\nmax_steps = 10\n')
    message = _one_line_exit_2(
        ["run", "--scenario", str(bad), "--dispatcher", "coop-hrl", *base], capsys
    )
    assert message.startswith(f"{bad}: episode: unknown key; did you mean ")
    fractional = ["--seed", "1", "--horizon", "100.5", "--out", str(tmp_path / "x")]
    message = _one_line_exit_2(
        ["run", "--scenario", "trash", "--dispatcher", "coop-hrl", *fractional], capsys
    )
    assert message == "--horizon 100.5: scenario 'trash' counts whole steps (testbed 'trash')"
    message = _one_line_exit_2(
        ["run", "--scenario", "trash", "--dispatcher", "coop-hrl", "--set", "alpha=2", *base],
        capsys,
    )
    assert message.startswith("dispatcher coop-hrl-v0 rejected its settings (alpha=2): ")
    assert not (tmp_path / "x").exists()  # nothing computed, nothing written
