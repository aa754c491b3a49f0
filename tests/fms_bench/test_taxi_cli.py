"""The taxi through the one front door: run, sweep, resume, policies, evaluate, report."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from testkit import one_line_exit_2 as _one_line_exit_2

from fms_bench.cli import main


def _summary(out: Path, dispatcher: str, seed: int = 1) -> dict[str, object]:
    path = out / "taxi-rate10" / dispatcher / f"seed-{seed}" / "summary.json"
    return json.loads(path.read_text())  # type: ignore[no-any-return]

def test_a_com_run_writes_the_taxis_measures_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "runs"
    argv = [
        "run", "--scenario", "taxi-rate10", "--dispatcher", "com-coop-hrl",
        "--dispatcher", "nearest-passenger", "--set", "com-coop-hrl:comm_cost=5",
        "--seeds", "2", "--horizon", "6000", "--out", str(out), "--workers", "1",
    ]  # fmt: skip
    assert main(argv) == 0
    summary = _summary(out, "com-coop-hrl-v0")
    assert summary["steps"] == 6000 and summary["horizon_unit"] == "steps"
    assert summary["dispatcher_kwargs"] == {"comm_cost": 5}
    stats = summary["dispatcher_stats"]
    assert isinstance(stats, dict) and 0.0 <= stats["communication_share"] <= 1.0
    assert stats["communication_cost_paid"] == 5 * stats["communications"]
    assert summary["communication_share"] == stats["communication_share"]
    assert "communication_share" not in _summary(out, "nearest-passenger-v0")
    for key in ("throughput_per_5000_steps", "mean_wait_steps"):
        assert isinstance(summary[key], float)
    with (out / "results.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert {row["headline"] for row in rows} == {"throughput_per_5000_steps"}
    series = (out / "taxi-rate10/nearest-passenger-v0/seed-1/timeseries.csv").read_text()
    assert series.splitlines()[0].startswith("t_steps,throughput_per_5000_steps,")
    assert "Testbed taxi" in (out / "report.md").read_text()
    # --resume finds every run complete and runs nothing again.
    before = (out / "taxi-rate10/com-coop-hrl-v0/seed-1/summary.json").read_text()
    assert main([*argv, "--resume"]) == 0
    assert (out / "taxi-rate10/com-coop-hrl-v0/seed-1/summary.json").read_text() == before


def test_policies_train_and_evaluate_on_the_taxi(tmp_path: Path) -> None:
    train = tmp_path / "train"
    argv = [
        "train", "--scenario", "taxi-rate10", "--dispatcher", "coop-hrl", "--seeds", "2",
        "--horizon", "5000", "--out", str(train), "--workers", "1", "--no-report",
    ]  # fmt: skip
    assert main(argv) == 0
    assert (train / "taxi-rate10/coop-hrl-v0/seed-1/policy.npz").is_file()
    evaluate = tmp_path / "eval"
    argv = ["evaluate", str(train), "--seeds", "2", "--out", str(evaluate), "--no-report"]
    assert main([*argv, "--workers", "1"]) == 0
    frozen = _summary(evaluate, "coop-hrl-v0", 1001)
    assert frozen["evaluation"] is True
    assert frozen["policy_trained_on"]["agvs"] == 2  # type: ignore[index]
    # The taxi's own baseline, not the plant's industrial rules.
    assert (evaluate / "taxi-rate10/nearest-passenger-v0/seed-1001/summary.json").is_file()
    assert not (evaluate / "taxi-rate10/nsf-v0").exists()


def test_a_policy_of_another_taxi_count_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    policy = tmp_path / "p.npz"
    argv = [
        "run", "--scenario", "taxi-rate10", "--dispatcher", "selfish-hrl", "--seed", "1",
        "--horizon", "2000", "--out", str(tmp_path / "a"), "--no-report",
        "--save-policy", str(policy),
    ]  # fmt: skip
    assert main(argv) == 0
    three = tmp_path / "three.toml"
    three.write_text('extends = "taxi-rate10"\nname = "three"\ntaxis = 3\n')
    capsys.readouterr()
    message = _one_line_exit_2(
        [
            "run",
            "--scenario",
            str(three),
            "--dispatcher",
            "selfish-hrl",
            "--seed",
            "1",
            "--horizon",
            "2000",
            "--out",
            str(tmp_path / "b"),
            "--load-policy",
            str(policy),
        ],
        capsys,
    )
    assert message.endswith("policy trained with 2 AGV(s), scenario 'three' has 3")


def test_a_dispatcher_of_another_testbed_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["--seed", "1", "--horizon", "100", "--out", str(tmp_path / "x")]
    message = _one_line_exit_2(
        ["run", "--scenario", "taxi-rate10", "--dispatcher", "nsf", *base], capsys
    )
    assert message == (
        "dispatcher 'nsf-v0' does not run on the taxi (allowed: com-coop-hrl-v0, "
        "coop-hrl-v0, flat-q-v0, nearest-passenger-v0, selfish-hrl-v0, single-hrl-v0)"
    )
    message = _one_line_exit_2(
        ["run", "--scenario", "paper", "--dispatcher", "nearest-passenger", *base], capsys
    )
    assert message == (
        "dispatcher 'nearest-passenger-v0' does not run on the plant (testbed 'plant'); it is a "
        "controller of testbed 'taxi'"
    )
    message = _one_line_exit_2(
        [
            "run",
            "--scenario",
            "taxi-rate10",
            "--dispatcher",
            "coop-hrl",
            "--set",
            "comm_cost=1",
            *base,
        ],
        capsys,
    )
    assert message.startswith("dispatcher coop-hrl-v0 rejected its settings (comm_cost=1): ")
    assert not (tmp_path / "x").exists()  # nothing computed, nothing written
