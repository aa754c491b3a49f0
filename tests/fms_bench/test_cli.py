"""The fms-bench command line: files written, determinism, user errors exit 2."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fms import callgrind
from fms_bench import instructions
from fms_bench.cli import main

SUMMARY_KEYS = {
    "scenario",
    "dispatcher",
    "seed",
    "horizon_s",
    "warmup_s",
    "throughput_per_min",
    "bound_per_min",
    "assemblies_delivered",
    "parts_arrived",
    "primitive_actions",
    "wall_s",
}


def _summary(out: Path, scenario: str, dispatcher: str, seed: int) -> dict[str, object]:
    path = out / scenario / dispatcher / f"seed-{seed}" / "summary.json"
    return json.loads(path.read_text())


def _without_wall(summary: dict[str, object]) -> dict[str, object]:
    return {key: value for key, value in summary.items() if not key.startswith("wall")}


def test_run_writes_the_run_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x"
    args = ["run", "--scenario", "paper", "--dispatcher", "nsf", "--seed", "1"]
    assert main([*args, "--horizon", "3000", "--out", str(out), "--no-report"]) == 0
    run = out / "paper" / "nsf-v0" / "seed-1"
    assert sorted(p.name for p in run.iterdir()) == [
        "provenance.json",
        "scenario.toml",
        "summary.json",
        "timeseries.csv",
    ]
    summary = _summary(out, "paper", "nsf-v0", 1)
    assert summary.keys() >= SUMMARY_KEYS
    assert summary["bound_per_min"] == 10.0
    assert 0 < summary["throughput_per_min"] <= summary["bound_per_min"]  # type: ignore[operator]
    provenance = json.loads((run / "provenance.json").read_text())
    assert {"version", "git_commit", "python", "command_line", "wall_s"} <= provenance.keys()
    with (run / "timeseries.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [float(row["t_s"]) for row in rows] == [600.0, 1200.0, 1800.0, 2400.0, 3000.0]
    with (out / "results.csv").open() as handle:
        results = list(csv.DictReader(handle))
    assert len(results) == 1 and results[0]["dispatcher"] == "nsf-v0"
    printed = capsys.readouterr().out
    assert "nsf-v0" in printed and "thr/min" in printed


def test_the_resolved_scenario_file_reruns_to_the_same_summary(tmp_path: Path) -> None:
    first, second = tmp_path / "a", tmp_path / "b"
    base = ["run", "--dispatcher", "fcfs", "--horizon", "2000", "--no-report"]
    assert main([*base, "--scenario", "paper-slow", "--out", str(first)]) == 0
    resolved = first / "paper-slow" / "fcfs-v0" / "seed-1" / "scenario.toml"
    assert main([*base, "--scenario", str(resolved), "--out", str(second)]) == 0
    assert _without_wall(_summary(first, "paper-slow", "fcfs-v0", 1)) == _without_wall(
        _summary(second, "paper-slow", "fcfs-v0", 1)
    )


def test_same_command_twice_gives_identical_summaries(tmp_path: Path) -> None:
    summaries = []
    for name in ("one", "two"):
        out = tmp_path / name
        argv = ["run", "--dispatcher", "random", "--seed", "5", "--horizon", "2000", "--no-report"]
        assert main([*argv, "--out", str(out)]) == 0
        summaries.append(_summary(out, "paper", "random-v0", 5))
    assert _without_wall(summaries[0]) == _without_wall(summaries[1])
    assert "wall_s" in summaries[0]


def test_parts_arrived_is_the_same_under_every_dispatcher(tmp_path: Path) -> None:
    """The first command (no --scenario) runs paper, where the rules tie, and paper-fleet,
    where they differ; each scenario's rules see the same arrivals."""
    argv = ["run", "--horizon", "6000", "--seed", "2", "--no-report", "--out", str(tmp_path)]
    assert main(argv) == 0
    with (tmp_path / "results.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    rules = ["fcfs-v0", "hqf-v0", "nsf-v0", "mroqs-v0", "random-v0"]
    rules += ["nv-v0", "sttf-reassign-v0", "mod-sttf-v0", "multi-attribute-v0"]
    for scenario in ("paper", "paper-fleet"):
        mine = [row for row in rows if row["scenario"] == scenario]
        assert [row["dispatcher"] for row in mine] == rules
        assert len({row["parts_arrived"] for row in mine}) == 1
        assert {row["score_name"] for row in mine} == {"throughput"}
    fleet = [float(row["score"]) for row in rows if row["scenario"] == "paper-fleet"]
    assert max(fleet) > 1.1 * min(fleet)  # the rules differ


def test_list_names_scenarios_and_dispatchers(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    printed = capsys.readouterr().out
    for name in ("paper", "paper-slow", "paper-cap1", "fcfs-v0", "hqf-v0", "nsf-v0", "mroqs-v0"):
        assert name in printed


def _user_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        raise SystemExit(main(argv))
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def test_misspelt_scenario_key_exits_2_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('extends = "paper"\n[agvs]\ncuont = 3\n')
    err = _user_error(["run", "--scenario", str(bad), "--out", str(tmp_path / "o")], capsys)
    assert "agvs.cuont" in err and "did you mean 'count'" in err and "bad.toml" in err
    assert not (tmp_path / "o").exists()


def test_unknown_dispatcher_exits_2_with_a_suggestion(capsys: pytest.CaptureFixture[str]) -> None:
    err = _user_error(["run", "--dispatcher", "nfs"], capsys)
    assert "unknown dispatcher 'nfs'" in err and "did you mean 'nsf'" in err


def test_unknown_scenario_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    err = _user_error(["run", "--scenario", "papr"], capsys)
    assert "papr" in err and "paper" in err


def test_bad_toml_and_bad_value_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("[agvs\ncount = 3\n")
    assert "broken.toml" in _user_error(["run", "--scenario", str(broken)], capsys)
    negative = tmp_path / "negative.toml"
    negative.write_text("[machines]\ninput_capacity = 0\n")
    assert "machines.input_capacity" in _user_error(["run", "--scenario", str(negative)], capsys)


def test_bad_horizon_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--horizon", "-5"])
    assert exit_info.value.code == 2
    assert "must be positive" in capsys.readouterr().err


def test_bench_prints_its_figures(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--horizon", "200", "--repeat", "1"]) == 0
    printed = capsys.readouterr().out
    assert "primitive actions per s" in printed and "cost per action / bare event" in printed


def test_bench_times_the_protocols_training_run(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # --workload protocol: paper-slow, and the learner's final planning inside the timing.
    from learners.agv_dispatchers import HierarchicalLearner

    ended: list[int] = []
    end_training = HierarchicalLearner.end_training

    def counted(self: HierarchicalLearner) -> None:
        ended.append(1)
        end_training(self)

    monkeypatch.setattr(HierarchicalLearner, "end_training", counted)
    argv = ["bench", "--workload", "protocol", "--dispatcher", "coop-hrl", "--horizon", "300"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("scenario paper-slow, dispatcher coop-hrl-v0, seed 1, 300 simulated")
    assert "best of 1" in printed and "workload: the protocol's training run" in printed
    assert "cost per action / bare event" in printed and "suite scenarios" not in printed
    assert ended == [1]


@pytest.mark.skipif(not instructions.available(), reason="valgrind is not installed")
def test_bench_counts_instructions(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "--horizon", "200", "--repeat", "1", "--no-suite", "--instructions"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    figures = {
        line.split(":")[0].strip(): line.split(":")[1].strip()
        for line in printed.split("counting ...")[1].splitlines()
        if ":" in line
    }
    per_action = float(figures["per primitive action"].replace(",", ""))
    per_event = float(figures["per bare SimPy event"].replace(",", ""))
    ratio = float(figures["cost per action / bare event, in instructions"])
    # A bare SimPy event is thousands of instructions, and an NSF action costs more than one.
    assert 1_000 < per_event < per_action
    assert ratio == pytest.approx(per_action / per_event, abs=0.01)


def test_bench_instructions_need_valgrind(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(callgrind.shutil, "which", lambda name: None)
    assert main(["bench", "--horizon", "200", "--instructions"]) == 2
    error = capsys.readouterr().err
    assert "--instructions counts instructions under valgrind" in error
    assert "primitive actions" not in error


def test_an_instruction_counted_run_is_the_run(capsys: pytest.CaptureFixture[str]) -> None:
    # What the counted process runs: the same run as simulate, set-up apart.
    from dispatchers import make
    from fms.run import simulate
    from fms.scenario import load_scenario

    instructions.main(["run", "paper", "nsf", "3", "300"])
    printed = capsys.readouterr().out
    result = simulate(load_scenario("paper"), make("nsf-v0"), seed=3, horizon_s=300.0)
    assert printed == f"primitive actions: {result.summary['primitive_actions']}\n"


def test_bench_sweep_prints_wall_times_and_speedups(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench-sweep", "--dispatcher", "nsf", "--seeds", "2", "--horizon", "200"]
    assert main([*argv, "--executor", "local", "--workers", "1", "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert "1 dispatchers (nsf-v0) x 2 seeds x 200 simulated s = 2 runs" in printed
    lines = [line.split() for line in printed.splitlines() if line.startswith("local")]
    assert [(line[0], line[1], line[3]) for line in lines] == [
        ("local", "1", "1.00x"),
        ("local", "2", lines[1][3]),
    ]
    assert lines[1][3].endswith("x") and float(lines[1][3][:-1]) > 0


def test_bench_reports_the_suite_scenarios_speeds(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--horizon", "300", "--repeat", "1"]) == 0
    printed = capsys.readouterr().out
    assert "suite scenarios (300 simulated s, best of 1):" in printed
    rows = printed.split("suite scenarios")[1].splitlines()[2:]
    assert [row.split()[0] for row in rows] == [
        "paper-breakdowns",
        "paper-fleet",
        "paper-rush",
        "plant8",
        "plant8-zones",
    ]
    assert all(int(row.split()[1].replace(",", "")) > 0 for row in rows)


@pytest.mark.parametrize(("given", "expected"), [(None, "1"), ("2", "2")])
def test_the_command_line_runs_one_blas_thread_unless_told(
    given: str | None, expected: str
) -> None:
    # OpenBLAS's idle threads took time slices from the sweep's workers (fms_bench/__init__.py).
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    code = "import fms_bench, numpy, os; print(os.environ['OPENBLAS_NUM_THREADS'])"
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert done.stdout.strip() == expected
