"""Tests for reports.reproduction: the verdict of each kind of test from paired intervals,
the paper's number beside ours with the ratio and the ceiling, and the claim's verdict."""

from __future__ import annotations

from typing import Any

import pandas as pd
import pytest

from reports.verdicts import (
    CONTRADICTED,
    INCONCLUSIVE,
    REPRODUCED,
    clock,
    combine,
    evaluate,
    level,
)


class _Stub:
    """Per-seed levels by label, and one ceiling, as the run files would give them."""

    def __init__(self, values: dict[str, dict[int, float]], ceiling: float = 10.0) -> None:
        self.values = values
        self.bound = ceiling

    def per_seed(self, scenario: str, label: str, *args: Any) -> dict[int, float]:
        return self.values.get(label, {})

    def ceiling(self, scenario: str, label: str) -> float:
        return self.bound


def _test(kind: str, **more: Any) -> dict[str, Any]:
    return {
        "kind": kind,
        "a": "a",
        "b": "b",
        "scenario": "paper",
        "metric": "throughput_per_min",
        "over": "last",
        "share": 0.1,
        "paper": None,
        "margin": 0.01,
        "beyond_paper": False,
        "claim": "",
        **more,
    }


B = {1: 5.0, 2: 6.0, 3: 7.0}


@pytest.mark.parametrize(
    ("kind", "a", "verdict"),
    [
        ("greater", {1: 5.5, 2: 6.6, 3: 7.4}, REPRODUCED),  # differences 0.5, 0.6, 0.4
        ("greater", {1: 4.5, 2: 5.4, 3: 6.6}, CONTRADICTED),
        ("greater", {1: 5.5, 2: 5.6, 3: 7.1}, INCONCLUSIVE),  # 0.5, -0.4, 0.1
        ("lower", {1: 4.5, 2: 5.4, 3: 6.6}, REPRODUCED),
        ("lower", {1: 5.5, 2: 6.6, 3: 7.4}, CONTRADICTED),
        ("not-greater", {1: 5.5, 2: 6.6, 3: 7.4}, CONTRADICTED),
        ("not-greater", {1: 4.5, 2: 5.4, 3: 6.6}, REPRODUCED),
        # differences 0.05, 0.0, 0.04: the interval's top is above 1% of b's mean (0.06)
        ("not-greater", {1: 5.05, 2: 6.0, 3: 7.04}, INCONCLUSIVE),
    ],
)
def test_ordering_verdicts_from_paired_intervals(
    kind: str, a: dict[int, float], verdict: str
) -> None:
    outcome = evaluate(_test(kind), _Stub({"a": a, "b": B}))  # type: ignore[arg-type]
    assert outcome.verdict == verdict


def test_a_paired_difference_counts_only_common_seeds() -> None:
    outcome = evaluate(
        _test("greater"),
        _Stub({"a": {1: 5.5, 2: 6.6, 3: 7.4, 4: 0.0}, "b": B}),  # type: ignore[arg-type]
    )
    assert outcome.verdict == REPRODUCED
    assert outcome.ours == "a − b: +0.500 [+0.252, +0.748] (n=3)"
    assert outcome.paper == "a > b"


def test_one_common_seed_is_inconclusive() -> None:
    outcome = evaluate(_test("greater"), _Stub({"a": {1: 9.0}, "b": {1: 1.0}}))  # type: ignore[arg-type]
    assert (outcome.verdict, outcome.note) == (INCONCLUSIVE, "fewer than two common seeds")


def test_a_number_of_the_paper_beside_ours_with_the_ratio() -> None:
    outcome = evaluate(_test("value", paper=2.6), _Stub({"a": B}))  # type: ignore[arg-type]
    assert outcome.verdict == CONTRADICTED  # 6.0 [3.516, 8.484] does not hold 2.6
    assert (outcome.ours, outcome.paper, outcome.ratio) == (
        "a: 6.000 [3.516, 8.484] (n=3)",
        "2.6",
        "2.31",
    )
    assert outcome.note == ""
    held = evaluate(_test("value", paper=5.0), _Stub({"a": B}))  # type: ignore[arg-type]
    assert (held.verdict, held.ratio) == (REPRODUCED, "1.2")


def test_a_number_above_the_ceiling_is_said_to_be_impossible() -> None:
    outcome = evaluate(
        _test("value", paper=2.6),
        _Stub({"a": {1: 1.7, 2: 1.8}}, ceiling=1.818),  # type: ignore[arg-type]
    )
    assert outcome.note == (
        "the paper's 2.6 exceeds this scenario's ceiling 1.818/min: it cannot hold under the "
        "stated parameters"
    )


def test_a_claim_is_reproduced_only_if_every_test_is() -> None:
    assert combine([REPRODUCED, REPRODUCED]) == REPRODUCED
    assert combine([REPRODUCED, INCONCLUSIVE]) == INCONCLUSIVE
    assert combine([REPRODUCED, INCONCLUSIVE, CONTRADICTED]) == CONTRADICTED
    assert combine([]) == INCONCLUSIVE


def test_level_is_the_mean_of_the_first_or_last_share_of_windows() -> None:
    frame = pd.DataFrame({"t_s": [4, 1, 2, 3, 5], "x": [4.0, 1.0, 2.0, 3.0, 5.0]})
    assert level(frame, "x", "last", 0.4) == 4.5
    assert level(frame, "x", "first", 0.4) == 1.5
    assert level(frame, "x", "first", 0.01) == 1.0  # at least one window


def test_another_testbed_s_clock_orders_its_windows() -> None:
    frame = pd.DataFrame({"t_steps": [10000, 5000], "mean_wait_steps": [3.0, 9.0]})
    assert clock(frame) == "t_steps"
    assert level(frame, "mean_wait_steps", "first", 0.5) == 9.0


def test_the_clock_is_the_one_the_rows_fill_when_testbeds_share_a_folder() -> None:
    # 200,000 s on the plant and 200,000 steps on the taxi share runs/default-200000s/: the
    # taxi's rows there carry an empty t_s beside their t_steps.
    taxi = pd.DataFrame(
        {"t_s": [float("nan")] * 2, "t_steps": [10000, 5000], "mean_wait_steps": [3.0, 9.0]}
    )
    assert clock(taxi) == "t_steps"
    assert level(taxi, "mean_wait_steps", "first", 0.5) == 9.0
    plant = pd.DataFrame({"t_steps": [float("nan")] * 2, "t_s": [600.0, 1200.0]})
    assert clock(plant) == "t_s"


def test_a_figure_names_its_scenario_and_metric_when_neighbours_could_be_confused() -> None:
    # Figure 15 tests one pair on three scenarios, Figure 13 on two metrics.
    stub = _Stub({"a": {1: 2.0, 2: 4.0}, "b": {1: 3.0, 2: 4.0}})
    test = _test("lower", scenario="taxi-rate5", metric="mean_wait_steps")
    assert evaluate(test, stub, scenarios=3).ours.startswith(  # type: ignore[arg-type]
        "taxi-rate5, mean_wait_steps: a − b: -0.500 ["
    )
    assert evaluate(test, stub).ours.startswith("mean_wait_steps: a − b: ")  # type: ignore[arg-type]
    assert evaluate(_test("lower"), stub).ours.startswith("a − b: ")  # type: ignore[arg-type]


class _Columns(_Stub):
    """Per-seed levels by (label, metric): a run's headline and its context columns."""

    def __init__(self, values: dict[tuple[str, str], dict[int, float]]) -> None:
        super().__init__({})
        self.by_metric = values

    def per_seed(self, scenario: str, label: str, metric: str, *args: Any) -> dict[int, float]:
        return self.by_metric.get((label, metric), {})

    def served(self, scenario: str, label: str) -> tuple[list[float], list[int]]:
        if label == "fcfs":
            return [0.99, 0.98, 0.97, 0.96], []
        return ([0.0, 0.0, 0.0, 0.8], [1, 2, 3]) if label == "nsf@locks" else ([], [])


def test_the_levels_say_which_seeds_stopped_and_show_the_context_columns() -> None:
    from reports.document import Section
    from reports.reproduction import _levels_table

    plant = _Columns(
        {
            ("fcfs", "throughput_per_min"): {1: 9.9, 2: 9.95},
            ("fcfs@locks", "throughput_per_min"): {1: 0.0, 2: 0.0},
            ("nsf@locks", "throughput_per_min"): {1: 0.0, 2: 6.1},
        }
    )
    runs = [{"label": label, "scenario": "paper"} for label in ("fcfs", "fcfs@locks", "nsf@locks")]
    section = Section(title="rules")
    _levels_table(section, runs, plant, "throughput_per_min", titled=False)  # type: ignore[arg-type]
    ((_, table),) = section.tables
    assert table.header[-4:] == [
        "ceiling",
        "share",
        "seeds stopped",
        "served mix, last 10% of windows",
    ]
    assert [row[-2] for row in table.rows] == ["0 of 2", "2 of 2", "1 of 2"]
    assert [row[-1] for row in table.rows] == ["99/98/97/96 %", "—", "0/0/0/80 % ⚠ 1 2 3"]
    assert "a locked shop" in table.note
    assert (
        "fcfs on paper: every part type; nsf@locks on paper: type 4 (⚠ leaves 1, 2, 3 "
        "underserved)" in section.intro[-1]
    )
    taxi = _Columns(
        {
            ("rule", "throughput_per_5000_steps"): {1: 910.0, 2: 920.0},
            ("rule", "arrived"): {1: 2000.0, 2: 2010.0},
            ("rule", "refused_share"): {1: 0.5, 2: float("nan")},  # a window without arrivals
        }
    )
    section = Section(title="taxi")
    _levels_table(
        section,
        [{"label": "rule", "scenario": "taxi-rate10-per-station"}],
        taxi,  # type: ignore[arg-type]
        "throughput_per_5000_steps",
        titled=False,
        context=("arrived", "refused_share"),
    )
    ((_, table),) = section.tables
    assert table.header == [
        "dispatcher",
        "scenario",
        "throughput_per_5000_steps, last 10% of windows",
        "arrived",
        "refused_share",
    ]
    assert table.rows[0][-2:] == ["2005.000", "0.500"]
