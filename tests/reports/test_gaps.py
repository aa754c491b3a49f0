"""reports.gaps: the suite table, best and worst by each scenario's score, paired gap."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from fms.scenario import load_scenario, replace_in
from fms_bench.runner import RunSpec, execute
from reports import build_report
from reports.gaps import gaps, main, markdown
from reports.runs import load_runs
from reports.stats import paired_difference

COLUMNS = ("scenario", "dispatcher", "seed", "status", "score_name", "score")


def _write(path: Path, rows: list[tuple[object, ...]]) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    with (path / "results.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(COLUMNS)
        writer.writerows(rows)
    return path


def test_best_and_worst_follow_the_direction_of_each_score(tmp_path: Path) -> None:
    rows = []
    for seed, (a, b) in enumerate([(1.0, 0.8), (1.1, 0.8), (0.9, 0.7)], start=1):
        rows += [("t", "a", seed, "ok", "throughput", a), ("t", "b", seed, "ok", "throughput", b)]
        rows += [
            ("f", "a", seed, "ok", "flow_time", 100 * a),
            ("f", "b", seed, "ok", "flow_time", 100 * b),
        ]
    rows.append(("t", "c", 1, "failed", "throughput", ""))  # a failed run is left out
    found = {gap.scenario: gap for gap in gaps(_write(tmp_path, rows) / "results.csv")}
    assert (found["t"].best, found["t"].worst) == ("a", "b")
    assert (found["f"].best, found["f"].worst) == ("b", "a")  # lower flow time is better
    assert found["t"].relative == pytest.approx(0.7 / 3)  # (1.0 - 0.7667) / 1.0
    expected = paired_difference({1: 0.8, 2: 0.8, 3: 0.7}, {1: 1.0, 2: 1.1, 3: 0.9})
    assert found["t"].paired == expected
    table = markdown(list(found.values()))
    assert "| `t` | throughput/min, higher better | 1.000 ± " in table
    assert "| a | b | 23% | -0.233 ± " in table


def test_a_folder_without_results_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"reports.gaps: no results.csv in {tmp_path}\n"


def test_the_report_marks_what_grows_with_the_horizon_and_explains_shares(
    tmp_path: Path,
) -> None:
    # paper's raw share exceeds 100 % on some seeds; it is overloaded (scored by throughput).
    scenario = replace_in(load_scenario("paper"), **{"metrics.warmup_s": 200.0})
    for seed in (2, 3):
        spec = RunSpec(scenario=scenario, dispatcher="nsf", seed=seed, horizon_s=1500)
        assert execute(spec, tmp_path)["status"] == "ok"
    runs = load_runs([tmp_path])
    assert list(runs.summaries["score_name"]) == ["throughput", "throughput"]
    page = build_report([tmp_path], out=tmp_path / "r").with_suffix(".md").read_text()
    assert "flow time (s) ‡" in page and "WIP (items) ‡" in page
    assert "‡ grows with the horizon" in page
    assert "served mix" in page and "throughput /min (all types)" in page
