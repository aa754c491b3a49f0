"""The learners through the CLI: settings, policy files, evaluation, table statistics."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fms_bench.cli import main


def _summary(out: Path, dispatcher: str, seed: int = 1) -> dict[str, object]:
    return json.loads((out / "paper" / dispatcher / f"seed-{seed}" / "summary.json").read_text())


def test_a_learner_runs_saves_loads_and_evaluates(tmp_path: Path) -> None:
    policy = tmp_path / "coop.npz"
    first = tmp_path / "learn"
    args = ["run", "--dispatcher", "coop-hrl", "--horizon", "400", "--no-report", "--quiet"]
    assert main([*args, "--out", str(first), "--save-policy", str(policy)]) == 0
    learned = _summary(first, "coop-hrl-v0")
    stats = learned["dispatcher_stats"]
    assert isinstance(stats, dict) and stats["table_entries"] > 0 and stats["table_bytes"] > 0
    assert policy.is_file()

    frozen = tmp_path / "eval"
    argv = [*args, "--out", str(frozen), "--load-policy", str(policy), "--eval", "--seed", "2"]
    assert main(argv) == 0
    evaluated = _summary(frozen, "coop-hrl-v0", seed=2)
    # Evaluation learns nothing: the tables are exactly the loaded ones.
    assert evaluated["dispatcher_stats"]["table_entries"] == stats["table_entries"]  # type: ignore[index]


def test_learner_settings_from_the_cli_and_a_config_file(tmp_path: Path) -> None:
    config = tmp_path / "learners.toml"
    config.write_text(
        '[selfish-hrl]\ngamma = 0.95\nepsilon = {kind = "paper", start = 0.2, hold = 100}\n'
    )
    out = tmp_path / "out"
    argv = ["run", "--dispatcher", "selfish-hrl", "--horizon", "200", "--no-report", "--quiet"]
    assert main([*argv, "--config", str(config), "--set", "alpha=0.1", "--out", str(out)]) == 0
    kwargs = _summary(out, "selfish-hrl-v0")["dispatcher_kwargs"]
    assert kwargs == {
        "alpha": 0.1,
        "gamma": 0.95,
        "epsilon": {"kind": "paper", "start": 0.2, "hold": 100},
    }


def test_an_unknown_learner_setting_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "--dispatcher", "coop-hrl", "--set", "alpah=0.1", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "alpah" in err and "coop-hrl" in err and "Traceback" not in err


def test_a_corrupt_policy_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    argv = ["run", "--dispatcher", "coop-hrl", "--horizon", "50", "--load-policy", str(bad)]
    code = main([*argv, "--out", str(tmp_path / "o"), "--no-report", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2  # found before any run starts
    assert "bad.npz" in err and "not a policy file" in err and "Traceback" not in err
    assert not (tmp_path / "o" / "results.csv").exists()
