"""The train/evaluate protocol through the CLI: policies trained, checked, evaluated frozen."""

from __future__ import annotations

import csv
import itertools
import json
import os
import re
import shutil
import stat
from pathlib import Path
from typing import Any

import pytest

from dispatchers import make
from dispatchers.registry import LEARNERS
from fms.run import simulate
from fms.scenario import load_scenario, replace_in
from fms_bench import protocol
from fms_bench.cli import main
from fms_bench.protocol import scenario_digest
from fms_bench.runner import RunSpec, execute
from learners.policy import read_policy_meta
from reports import evaluation as report_evaluation

QUIET = ["--quiet", "--workers", "1"]


def _summary(directory: Path) -> dict[str, Any]:
    return json.loads((directory / "summary.json").read_text())


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """coop-hrl trained on paper-slow, seeds 1 and 2, 400 simulated s each."""
    out = tmp_path_factory.mktemp("protocol") / "train"
    argv = ["train", "--scenario", "paper-slow", "--dispatcher", "coop-hrl", "--seeds", "2"]
    assert main([*argv, "--horizon", "400", "--out", str(out), *QUIET]) == 0
    return out


def test_train_saves_a_policy_recording_what_it_was_trained_on(trained: Path) -> None:
    run = trained / "paper-slow" / "coop-hrl-v0" / "seed-2"
    meta = read_policy_meta(run / "policy.npz")
    assert meta["trained_on"] == {
        "dispatcher": "coop-hrl-v0",
        "settings": {"mode": "coop"},
        "agvs": 4,
        "scenario": "paper-slow",
        "scenario_digest": scenario_digest(load_scenario("paper-slow")),
        "seeds": [2],
        "horizon_s": 400.0,
        "training_s": 400.0,
        "package_version": meta["trained_on"]["package_version"],
    }
    assert meta["trained_on"]["package_version"]
    assert meta["learner"] == "hrl-coop" and meta["agents"] == 4  # the learner's own part
    assert _summary(run)["saved_policy"] == str(run / "policy.npz")


def test_policy_files_follow_the_umask_like_every_other_output(trained: Path) -> None:
    run = trained / "paper-slow" / "coop-hrl-v0" / "seed-1"
    mode = stat.S_IMODE((run / "policy.npz").stat().st_mode)
    assert mode == stat.S_IMODE((run / "summary.json").stat().st_mode)
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask


def test_evaluate_runs_the_frozen_policies_on_held_out_seeds_beside_the_rules(
    trained: Path, tmp_path: Path
) -> None:
    out = tmp_path / "eval"
    assert main(["evaluate", str(trained), "--rule", "nsf", "--out", str(out), *QUIET]) == 0
    rows = {(r["dispatcher"], int(r["seed"])): r for r in _rows(out)}
    assert sorted(rows) == [
        ("coop-hrl-v0", 1001),
        ("coop-hrl-v0", 1002),
        ("nsf-v0", 1001),
        ("nsf-v0", 1002),
    ]
    assert {r["status"] for r in rows.values()} == {"ok"}
    assert {r["transfer"] for r in rows.values()} == {"False"}
    for held, train_seed in ((1001, 1), (1002, 2)):
        summary = _summary(out / "paper-slow" / "coop-hrl-v0" / f"seed-{held}")
        policy = trained / "paper-slow" / "coop-hrl-v0" / f"seed-{train_seed}" / "policy.npz"
        assert summary["load_policy"] == str(policy)
        assert summary["evaluation"] is True and summary["horizon_s"] == 400.0
        assert summary["policy_trained_on"]["seeds"] == [train_seed]
        trained_stats = _summary(policy.parent)["dispatcher_stats"]
        # Frozen: the tables are exactly the trained ones.
        assert summary["dispatcher_stats"]["table_entries"] == trained_stats["table_entries"]
    record = json.loads((out / "protocol.json").read_text())
    assert record["held_out_seeds"] == [1001, 1002] and record["training_seeds"] == [1, 2]
    assert record["pairing"] == {"paper-slow/coop-hrl-v0": {"1001": 1, "1002": 2}}
    assert (out / record["training_dir"]).resolve() == trained.resolve()
    report = (out / "report.md").read_text()
    assert "## Online against frozen, held-out: paper-slow" in report
    # A frozen row carries the served-mix mark when the learner leaves a type underserved.
    assert re.search(r"\| coop-hrl-v0( ⚠)? \| frozen, held-out \| 1001, 1002 \|", report)
    assert "| coop-hrl-v0 | online (last 10 % of training) | 1, 2 |" in report
    assert "| coop-hrl-v0 | 1001 ← 1, 1002 ← 2 |" in report
    assert "Δ vs nsf-v0" in report
    assert "(figures/paper-slow-online-learning-curves.png)" in report
    assert (out / "figures" / "paper-slow-online-learning-curves.png").stat().st_size > 0

    again = tmp_path / "again"
    assert main(["evaluate", str(trained), "--rule", "nsf", "--out", str(again), *QUIET]) == 0
    strip = [{k: v for k, v in r.items() if k != "wall_s"} for r in _rows(again)]
    assert strip == [{k: v for k, v in r.items() if k != "wall_s"} for r in _rows(out)]


def test_a_nested_evaluation_stays_out_of_the_training_report(
    trained: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "train"
    shutil.copytree(trained, copy)
    assert main(["evaluate", str(copy), "--rule", "nsf", "--no-report", *QUIET]) == 0
    assert (copy / "eval" / "paper-slow" / "nsf-v0" / "seed-1001" / "summary.json").exists()
    assert main(["report", str(copy)]) == 0
    assert "1001" not in (copy / "report.md").read_text()


def test_held_out_seeds_that_were_training_seeds_are_refused(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    code = main(["evaluate", str(trained), "--seed", "2", "--seed", "1003", "--out", str(out)])
    assert code == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: held-out seed(s) 2 were training seeds of {trained} (1, 2); "
        "choose disjoint seeds (default 1001 upward) or add --allow-seed-overlap\n"
    )
    assert not out.exists()


def test_evaluating_on_another_scenario_is_refused_unless_it_is_a_transfer_study(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    argv = ["evaluate", str(trained), "--scenario", "paper", "--horizon", "50", "--rule", "nsf"]
    assert main([*argv, "--out", str(out), *QUIET]) == 2
    policy = trained / "paper-slow" / "coop-hrl-v0" / "seed-1" / "policy.npz"
    assert capsys.readouterr().err == (
        f"fms-bench: error: {policy}: policy trained on scenario 'paper-slow', this run's "
        "scenario 'paper' is another plant (scenario digests differ); evaluate on --scenario "
        "paper-slow, or add --allow-other-scenario for a transfer study\n"
    )
    assert not out.exists()
    argv += ["--allow-other-scenario", "--seeds", "1", "--no-report"]
    assert main([*argv, "--out", str(out), *QUIET]) == 0
    rows = {r["dispatcher"]: r for r in _rows(out)}
    assert rows["coop-hrl-v0"]["transfer"] == "True" and rows["nsf-v0"]["transfer"] == "False"
    summary = _summary(out / "paper" / "coop-hrl-v0" / "seed-1001")
    assert summary["transfer"] is True
    assert summary["policy_trained_on"]["scenario"] == "paper-slow"


def test_run_load_policy_checks_the_scenario_and_the_agent_count(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    policy = trained / "paper-slow" / "coop-hrl-v0" / "seed-1" / "policy.npz"
    two = tmp_path / "two.toml"
    two.write_text(
        'extends = "paper-slow"\nname = "two"\n[agvs]\ncount = 2\nstart = ["x100y60", "x100y70"]\n'
    )
    argv = ["run", "--dispatcher", "coop-hrl", "--load-policy", str(policy), "--eval"]
    assert main([*argv, "--scenario", str(two), "--out", str(tmp_path / "o"), *QUIET]) == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: --load-policy: {policy}: policy trained with 4 AGV(s), scenario "
        "'two' has 2\n"
    )
    # The same plant under another name is the same scenario: no transfer.
    renamed = tmp_path / "renamed.toml"
    renamed.write_text('extends = "paper-slow"\nname = "renamed"\n')
    out = tmp_path / "ok"
    argv += ["--scenario", str(renamed), "--horizon", "50", "--no-report"]
    assert main([*argv, "--out", str(out), *QUIET]) == 0
    assert _summary(out / "renamed" / "coop-hrl-v0" / "seed-1")["transfer"] is False


@pytest.fixture(scope="module")
def every_learner(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A policy of every registered learner, trained for 50 s on paper-slow."""
    out = tmp_path_factory.mktemp("learners") / "train"
    argv = ["train", "--scenario", "paper-slow", "--horizon", "50", "--no-report"]
    for learner in LEARNERS:
        argv += ["--dispatcher", learner]
    assert main([*argv, "--out", str(out), *QUIET]) == 0
    return out


@pytest.mark.parametrize(("trained_by", "loaded_into"), list(itertools.permutations(LEARNERS, 2)))
def test_every_mismatched_learner_pair_is_refused_before_any_run(
    every_learner: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    trained_by: str,
    loaded_into: str,
) -> None:
    policy = every_learner / "paper-slow" / trained_by / "seed-1" / "policy.npz"
    out = tmp_path / "o"
    argv = ["run", "--scenario", "paper-slow", "--dispatcher", loaded_into, "--eval"]
    assert main([*argv, "--load-policy", str(policy), "--out", str(out), *QUIET]) == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: --load-policy: {policy}: policy trained by {trained_by}, not "
        f"{loaded_into}; a policy loads only into the dispatcher (id and version) that "
        "trained it\n"
    )
    assert not out.exists()


def test_a_policy_that_records_no_training_is_refused_unless_allowed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    learner: Any = make("coop-hrl")
    simulate(load_scenario("paper-slow"), learner, seed=1, horizon_s=50)
    policy = tmp_path / "bare.npz"
    learner.save_policy(policy)  # through the API: no run recorded what it trained on
    argv = ["run", "--scenario", "paper-slow", "--dispatcher", "coop-hrl", "--eval"]
    argv += ["--load-policy", str(policy), "--horizon", "50", "--no-report", *QUIET]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: --load-policy: {policy}: the policy does not record what it was "
        "trained on (saved outside a fms-bench run); add --allow-other-scenario to load it "
        "anyway\n"
    )
    assert main([*argv, "--out", str(tmp_path / "ok"), "--allow-other-scenario"]) == 0
    assert _rows(tmp_path / "ok")[0]["transfer"] == "True"


def test_a_failed_policy_save_keeps_the_run_files(
    tmp_path: Path, test_plugins: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    argv = ["run", "--dispatcher", "save-fails", "--horizon", "200", "--no-report", *QUIET]
    assert main([*argv, "--save-policy", str(tmp_path / "p.npz"), "--out", str(out)]) == 1
    run = out / "paper" / "save-fails-v0" / "seed-1"
    summary = _summary(run)
    assert summary["policy_save_error"] == "OSError: disk full"
    assert "saved_policy" not in summary
    assert summary["assemblies_delivered"] > 0
    assert (run / "timeseries.csv").exists() and (run / "provenance.json").exists()
    assert not (run / "error.json").exists()
    [row] = _rows(out)
    assert row["status"] == "ok" and row["error"] == "policy not saved: OSError: disk full"
    err = capsys.readouterr().err
    assert (
        "1 run(s) failed: paper-save-fails-v0-seed1 (policy not saved: OSError: disk full)" in err
    )
    assert not list(tmp_path.glob("*.npz")) and not list(tmp_path.glob(".*tmp*"))


def test_train_refuses_a_dispatcher_without_a_policy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", "--dispatcher", "nsf", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == (
        "fms-bench: error: dispatcher nsf-v0 has no policy to save (it has no save_policy() "
        "method)\n"
    )
    assert main(["train", "--out", str(tmp_path / "o")]) == 2
    assert "train needs --dispatcher" in capsys.readouterr().err


def test_evaluate_needs_a_training_sweep(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: {tmp_path}: no trained policies (no run directory with "
        f"summary.json and policy.npz); train first with fms-bench train --out {tmp_path}\n"
    )


def test_the_protocol_file_name_is_the_one_the_report_reads() -> None:
    assert protocol.PROTOCOL_FILE == report_evaluation.PROTOCOL_FILE


def test_a_renamed_scenario_has_the_same_digest_and_a_changed_one_another() -> None:
    slow = load_scenario("paper-slow")
    assert scenario_digest(replace_in(slow, name="copy", description="x")) == scenario_digest(slow)
    assert scenario_digest(replace_in(slow, **{"agvs.primitive_mean_s": 2.5})) != (
        scenario_digest(slow)
    )
    assert scenario_digest(load_scenario("paper")) != scenario_digest(slow)


def test_a_run_spec_given_a_mismatched_policy_fails_without_the_cli(
    trained: Path, tmp_path: Path
) -> None:
    policy = trained / "paper-slow" / "coop-hrl-v0" / "seed-1" / "policy.npz"
    spec = RunSpec(
        scenario=load_scenario("paper"),
        dispatcher="coop-hrl",
        seed=1,
        horizon_s=50,
        load_policy=policy,
        evaluation=True,
    )
    row = execute(spec, tmp_path)
    assert row["status"] == "failed"
    assert row["error"].startswith(f"PolicyError: {policy}: policy trained on scenario")


def test_the_report_keeps_the_whole_fleets_ceiling_beside_single_agent_learners(
    every_learner: Path, tmp_path: Path
) -> None:
    assert main(["report", str(every_learner), "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "throughput ceiling 1.818 assemblies/min" in report
    rows = {r["dispatcher"]: r for r in _rows(every_learner)}
    assert float(rows["single-hrl-v0"]["bound_per_min"]) == pytest.approx(60 / 132)
    assert float(rows["coop-hrl-v0"]["bound_per_min"]) == pytest.approx(240 / 132)


def test_evaluate_resumes_like_a_sweep(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    argv = ["evaluate", str(trained), "--rule", "nsf", "--seeds", "1", "--no-report"]
    assert main([*argv, "--out", str(out), "--workers", "1"]) == 0
    capsys.readouterr()
    assert main([*argv, "--out", str(out), "--workers", "1"]) == 2  # holds results
    assert "add --resume" in capsys.readouterr().err
    assert main([*argv, "--out", str(out), "--workers", "1", "--resume"]) == 0
    assert f"2 run(s) into {out}: 0 to run, 2 already complete" in capsys.readouterr().err


def test_evaluate_set_changes_the_evaluated_learners_settings_only(
    trained: Path, tmp_path: Path
) -> None:
    out = tmp_path / "greedy"
    argv = ["evaluate", str(trained), "--rule", "nsf", "--set", "evaluation_epsilon=0"]
    assert main([*argv, "--out", str(out), *QUIET]) == 0
    summary = _summary(out / "paper-slow" / "coop-hrl-v0" / "seed-1001")
    assert summary["dispatcher_kwargs"]["evaluation_epsilon"] == 0
    # A setting the learner does not take is refused before any run.
    bad = ["evaluate", str(trained), "--rule", "nsf", "--set", "bogus=1"]
    assert main([*bad, "--out", str(tmp_path / "bad"), *QUIET]) == 2
    assert not (tmp_path / "bad").exists()
