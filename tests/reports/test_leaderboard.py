"""Tests for reports.leaderboard: ranks, intervals, shares of the bound, the best rule, the
normalised score (0 random, 1 bound) in both score directions, runs that failed."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from reports.leaderboard import (
    leaderboard_markdown,
    read_runs_csv,
    scenario_boards,
    write_runs_csv,
)
from reports.stats import paired_difference, t_interval


def run(
    scenario: str,
    dispatcher: str,
    seed: int,
    score: float,
    *,
    family: str = "rule",
    name: str = "throughput",
    bound: float = 2.0,
    status: str = "ok",
    error: str = "",
    served: str = "",
    underserved: str = "",
) -> dict[str, Any]:
    return {
        "scenario": scenario,
        "dispatcher": dispatcher,
        "family": family,
        "seed": seed,
        "status": status,
        "score_name": name,
        "higher_is_better": name == "throughput",
        "score": score,
        "bound": bound,
        "error": error,
        "served_share_by_type": served,
        "underserved_types": underserved,
    }


ROWS = [
    *(run("busy", "random-v0", s, v) for s, v in ((1, 1.0), (2, 1.2))),
    *(run("busy", "nsf-v0", s, v) for s, v in ((1, 1.5), (2, 1.7))),
    *(run("busy", "fcfs-v0", s, v) for s, v in ((1, 1.2), (2, 1.0))),
    *(run("busy", "coop-hrl-v0", s, v, family="learner") for s, v in ((1, 1.7), (2, 1.5))),
    *(
        run("busy", "flat-q-v0", s, math.nan, family="learner", status="failed", error="E: no")
        for s in (1, 2)
    ),
    *(
        run("calm", "random-v0", s, v, name="flow_time", bound=100.0)
        for s, v in ((1, 300.0), (2, 300.0))
    ),
    *(
        run("calm", "nsf-v0", s, v, name="flow_time", bound=100.0)
        for s, v in ((1, 190.0), (2, 210.0))
    ),
    *(
        run("calm", "coop-hrl-v0", s, v, family="learner", name="flow_time", bound=100.0)
        for s, v in ((1, 250.0), (2, 250.0))
    ),
]


def test_ranks_shares_and_the_best_rule() -> None:
    busy, calm = scenario_boards(ROWS)
    assert [(e.dispatcher, e.rank) for e in busy.entries] == [
        ("coop-hrl-v0", 1),
        ("nsf-v0", 1),  # equal means share a rank
        ("fcfs-v0", 3),
        ("random-v0", 3),
    ]
    assert busy.best_rule == "nsf-v0"
    assert busy.entries[1].share == 1.6 / 2.0
    assert busy.not_ranked == {"flat-q-v0": "2 run(s) failed: E: no"}
    assert [e.dispatcher for e in calm.entries] == ["nsf-v0", "coop-hrl-v0", "random-v0"]
    assert calm.entries[0].share == 100.0 / 200.0  # lower is better: bound / flow time


def test_the_normalised_score_is_0_for_random_and_1_at_the_bound() -> None:
    busy, calm = scenario_boards(ROWS)
    normalised = {e.dispatcher: e.normalised for e in busy.entries}
    assert normalised["random-v0"] == 0.0
    assert math.isclose(normalised["nsf-v0"], (1.6 - 1.1) / (2.0 - 1.1))
    flow = {e.dispatcher: e.normalised for e in calm.entries}
    assert flow["nsf-v0"] == (200.0 - 300.0) / (100.0 - 300.0) == 0.5
    assert flow["coop-hrl-v0"] == 0.25


def test_a_scenario_where_random_reaches_the_bound_has_no_normalised_score() -> None:
    rows = [run("tie", d, 1, 1.995) for d in ("random-v0", "nsf-v0")]
    (board,) = scenario_boards(rows)
    assert all(math.isnan(e.normalised) for e in board.entries)


def test_the_markdown_shows_the_overall_and_each_scenario() -> None:
    text = leaderboard_markdown(ROWS)
    lines = text.splitlines()
    busy = (1.6 - 1.1) / (2.0 - 1.1)
    assert f"| 1 | `nsf-v0` | {(busy + 0.5) / 2:.3f} | {busy:.3f} | 0.500 |" in lines
    assert (
        f"| 2 | `coop-hrl-v0` (learner) | {(busy + 0.25) / 2:.3f} | {busy:.3f} | 0.250 |" in lines
    )
    assert "| 3 | `fcfs-v0` | 0.000 (1 of 2) | 0.000 | - |" in lines
    nsf = t_interval([1.5, 1.7])
    diff = paired_difference({1: 1.2, 2: 1.0}, {1: 1.5, 2: 1.7})
    assert (
        f"| 1 | `nsf-v0` ★ | 1.600 [{nsf.low:.3f}, {nsf.high:.3f}] | 80.0% | - | (best rule) | 2 |"
        in lines
    )
    assert "| 3 | `fcfs-v0` | 1.100 [" in text
    assert f"| 55.0% | - | {diff.mean:+.3f} [{diff.low:+.3f}, {diff.high:+.3f}] | 2 |" in text
    assert "**calm**: flow time s, lower is better; bound 100.0" in lines
    assert "Not ranked: `flat-q-v0`: 2 run(s) failed: E: no" in lines


def test_a_dispatcher_that_leaves_a_type_unserved_is_marked_everywhere() -> None:
    picker = [
        run("busy", "picker-v0", 1, 1.0, served="0 0 0 0.9", underserved="1 2 3"),
        run("busy", "picker-v0", 2, 1.2, served="0.1 0 0 0.7", underserved="2 3"),
    ]
    rows = [*ROWS, *picker]
    lines = leaderboard_markdown(rows).splitlines()
    (entry,) = [e for e in scenario_boards(rows)[0].entries if e.dispatcher == "picker-v0"]
    assert entry.served == pytest.approx((0.05, 0.0, 0.0, 0.8))
    assert entry.underserved == (1, 2, 3)
    assert "| 3 | `picker-v0` ⚠ | 0.000 (1 of 2) | 0.000 ⚠ | - |" in lines
    board = [line for line in lines if line.startswith("| 3 | `picker-v0` ⚠ | 1.100 [")]
    assert len(board) == 1 and "| 55.0% | 5/0/0/80 % ⚠ 1 2 3 |" in board[0]
    assert "| 1 | `nsf-v0` | " in "\n".join(lines)  # a dispatcher that serves every type: no mark


def test_the_runs_csv_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "runs.csv"
    write_runs_csv(ROWS, path)
    assert leaderboard_markdown(read_runs_csv(path)) == leaderboard_markdown(ROWS)
