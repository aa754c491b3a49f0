"""Dispatcher settings (--set, --config) and the learner hooks (policies, evaluation, stats)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fms_bench.cli import main
from fms_bench.settings import SettingsError, kwargs_for, load_config, parse_set

RUN = ["run", "--seed", "1", "--horizon", "600", "--workers", "1", "--no-report", "--quiet"]


def _summary(out: Path, dispatcher: str, seed: int = 1) -> dict[str, object]:
    return json.loads((out / "paper" / dispatcher / f"seed-{seed}" / "summary.json").read_text())


def test_set_values_are_toml_and_dotted_keys_nest(test_plugins: list[str]) -> None:
    assert parse_set("alpha=0.1").kwargs == {"alpha": 0.1}
    assert parse_set('epsilon.schedule="paper"').kwargs == {"epsilon": {"schedule": "paper"}}
    assert parse_set("sizes=[1, 2]").kwargs == {"sizes": [1, 2]}
    scoped = parse_set("tiny-learner:alpha=0.2")
    assert scoped.scope == "tiny-learner" and scoped.kwargs == {"alpha": 0.2}
    with pytest.raises(SettingsError, match=r"is not a TOML value.*strings need quotes"):
        parse_set("schedule=paper")
    with pytest.raises(SettingsError, match="expected \\[DISPATCHER:\\]KEY=VALUE"):
        parse_set("alpha")
    with pytest.raises(SettingsError, match="unknown dispatcher 'nope'"):
        parse_set("nope:alpha=1")


def test_config_tables_and_precedence(test_plugins: list[str], tmp_path: Path) -> None:
    config = tmp_path / "learners.toml"
    config.write_text(
        '[tiny-learner]\nalpha = 0.3\nepsilon = { schedule = "paper", start = 1.0 }\n'
        "[tiny-learner-v0]\nalpha = 0.4\n"
    )
    loaded = load_config(config)
    kwargs = kwargs_for("tiny-learner-v0", [loaded], [])
    assert kwargs == {"alpha": 0.4, "epsilon": {"schedule": "paper", "start": 1.0}}
    settings = [parse_set("epsilon.start=0.5"), parse_set("tiny-learner:alpha=0.9")]
    assert kwargs_for("tiny-learner-v0", [loaded], settings) == {
        "alpha": 0.9,
        "epsilon": {"schedule": "paper", "start": 0.5},
    }
    assert kwargs_for("nsf-v0", [loaded], []) == {}


def test_config_file_mistakes_name_the_file_and_key(tmp_path: Path) -> None:
    loose = tmp_path / "loose.toml"
    loose.write_text("alpha = 0.1\n")
    with pytest.raises(SettingsError, match=r"loose\.toml: key 'alpha' is outside a table"):
        load_config(loose)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[nfs]\nalpha = 0.1\n")
    with pytest.raises(SettingsError, match=r"unknown.toml: table \[nfs\] names no dispatcher"):
        load_config(unknown)
    with pytest.raises(SettingsError, match="no such file"):
        load_config(tmp_path / "missing.toml")


def test_kwargs_reach_the_dispatcher_and_the_summary(
    test_plugins: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = [*RUN, "--dispatcher", "tiny-learner", "--set", "alpha=0.25"]
    assert main([*argv, "--set", 'epsilon.schedule="paper"', "--out", str(out)]) == 0
    summary = _summary(out, "tiny-learner-v0")
    assert summary["dispatcher_kwargs"] == {"alpha": 0.25, "epsilon": {"schedule": "paper"}}
    assert summary["dispatcher_stats"] == {
        "table_entries": 42,
        "bytes": 1024,
        "alpha": 0.25,
        "evaluation": False,
        "loaded_alpha": None,
        "epsilon": {"schedule": "paper"},
    }
    # Other kwargs are another run: --resume refuses to replace it, naming the difference.
    assert main([*argv, "--set", "alpha=0.5", "--out", str(out), "--resume"]) == 2
    assert "dispatcher_kwargs is {'alpha': 0.25, 'epsilon': {'schedule': 'paper'}} there, " in (
        capsys.readouterr().err
    )
    assert _summary(out, "tiny-learner-v0")["dispatcher_kwargs"]["alpha"] == 0.25


def test_an_unknown_kwarg_exits_2_naming_key_and_dispatcher(
    test_plugins: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    assert main([*RUN, "--dispatcher", "tiny-learner", "--set", "beta=1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "dispatcher tiny-learner-v0: beta: unknown key; allowed: alpha, epsilon" in err
    assert err.count("\n") == 1
    assert main([*RUN, "--dispatcher", "nsf", "--set", "alpha=1", "--out", str(out)]) == 2
    assert "dispatcher nsf-v0: alpha: unknown key;" in capsys.readouterr().err
    assert main([*RUN, "--dispatcher", "tiny-learner", "--set", "alpha=7", "--out", str(out)]) == 2
    assert "rejected its settings (alpha=7): alpha must be in (0, 1]" in capsys.readouterr().err
    assert not out.exists()


def test_policies_are_saved_loaded_and_evaluated(test_plugins: list[str], tmp_path: Path) -> None:
    one = tmp_path / "one"
    policy = tmp_path / "policy.json"
    argv = [*RUN, "--dispatcher", "tiny-learner", "--set", "alpha=0.3"]
    assert main([*argv, "--save-policy", str(policy), "--out", str(one)]) == 0
    assert json.loads(policy.read_text()) == {"alpha": 0.3}
    assert _summary(one, "tiny-learner-v0")["saved_policy"] == str(policy)
    # Several runs: the file goes into each run directory, or to the {run} pattern.
    many = tmp_path / "many"
    several = [*argv, "--seed", "2", "--save-policy", "policy.json", "--out", str(many)]
    assert main(several) == 0
    for seed in (1, 2):
        assert (many / f"paper/tiny-learner-v0/seed-{seed}/policy.json").exists()
    pattern = str(tmp_path / "policies" / "{run}.json")
    assert main([*argv, "--seed", "2", "--save-policy", pattern, "--out", str(tmp_path / "p")]) == 0
    names = sorted(p.name for p in (tmp_path / "policies").iterdir())
    assert names == ["paper-tiny-learner-v0-seed1.json", "paper-tiny-learner-v0-seed2.json"]
    evaluated = tmp_path / "eval"
    argv = [*RUN, "--dispatcher", "tiny-learner", "--load-policy", str(policy), "--eval"]
    assert main([*argv, "--out", str(evaluated)]) == 0
    stats = _summary(evaluated, "tiny-learner-v0")["dispatcher_stats"]
    assert stats["evaluation"] is True and stats["loaded_alpha"] == 0.3  # type: ignore[index]


def test_policy_options_need_a_policy(
    test_plugins: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "x")
    assert main([*RUN, "--dispatcher", "nsf", "--save-policy", "p.npz", "--out", out]) == 2
    assert "dispatcher nsf-v0 has no policy to save" in capsys.readouterr().err
    existing = tmp_path / "p.npz"
    existing.write_text("")
    assert main([*RUN, "--dispatcher", "nsf", "--load-policy", str(existing), "--out", out]) == 2
    assert "dispatcher nsf-v0 has no policy to load" in capsys.readouterr().err
    assert main([*RUN, "--dispatcher", "nsf", "--eval", "--out", out]) == 2
    assert "dispatcher nsf-v0 has no policy to evaluate" in capsys.readouterr().err
    missing = str(tmp_path / "missing.npz")
    argv = [*RUN, "--dispatcher", "tiny-learner", "--load-policy", missing, "--out", out]
    assert main(argv) == 2
    assert f"--load-policy {missing}: no such file" in capsys.readouterr().err
    assert not Path(out).exists()


def test_a_rule_s_string_and_flag_settings_are_checked_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    for setting, message in (
        (
            'request_age="call"',
            "rejected its settings (request_age='call'): request_age must be one of "
            "'oldest-part', 'claim' (got 'call')",
        ),
        (
            'check_room="false"',
            "rejected its settings (check_room='false'): check_room must be true or false "
            "(got 'false')",
        ),
    ):
        argv = [*RUN, "--dispatcher", "fcfs", "--set", setting, "--out", str(out)]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"dispatcher fcfs-v0 {message}" in err and err.count("\n") == 1
    argv = [*RUN, "--dispatcher", "fcfs", "--set", 'request_age="claim"', "--out", str(out)]
    assert main(argv) == 0
    assert _summary(out, "fcfs-v0")["dispatcher_kwargs"] == {"request_age": "claim"}
