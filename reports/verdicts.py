"""The reproduction's verdicts: each test of an experiment judged from its runs' levels.

Verdicts, per test, from a two-sided 95% Student-t interval (``reports.stats``):

- ``greater`` (a above b) and ``lower`` (a below b): the paired differences a - b over the
  seeds both ran (common random numbers). Reproduced if the interval lies wholly on the
  claimed side of 0, contradicted if wholly on the other, inconclusive if it holds 0;
- ``not-greater`` (a no better than b): contradicted if the interval of a - b lies above 0,
  reproduced if its upper end is within the margin (a share of b's mean), else inconclusive;
- ``value`` (the paper's number): the interval of a's level over seeds; reproduced if it holds
  the paper's number, else contradicted; the ratio ours / paper beside it, and where the
  paper's number exceeds the scenario's throughput ceiling, that bound;
- fewer than two common seeds: inconclusive.

A claim is reproduced if every test of the paper's is, contradicted if any is, else
inconclusive; tests marked beyond the paper are shown and not counted.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reports import ReportError
from reports.mix import served_over_last
from reports.runs import RunSet, load_runs
from reports.stats import Interval, paired_difference, t_interval

LOWER_IS_BETTER = frozenset({"mean_wait_steps", "steps", "flow_time_mean_s", "wip"})
"""Time-series metrics where less is better (the ordering lists the best first)."""
REPRODUCED, CONTRADICTED, INCONCLUSIVE, NOT_RUNNABLE = (
    "reproduced",
    "contradicted",
    "inconclusive",
    "not yet runnable",
)


def clock(frame: pd.DataFrame) -> str:
    """The time column of a run's time series: ``t_s`` for the plant, the first column named
    ``t_...`` for another testbed (``t_steps``).

    Runs of one horizon share a folder whatever their testbed (200,000 s on the plant and
    200,000 steps on the taxi), so the folder's table holds both clocks: the column is the
    one these rows fill, not merely one that exists.
    """
    columns = [str(c) for c in frame.columns if str(c).startswith("t_")]
    columns.sort(key=lambda c: c != "t_s")  # the plant's clock first
    filled = [c for c in columns if frame[c].notna().any()]
    return (filled or columns)[0]


def level(frame: pd.DataFrame, metric: str, over: str, share: float) -> float:
    """One run's level: the mean of ``metric`` over its ``first`` or ``last`` ``share`` of
    windows (at least one window)."""
    values = frame.sort_values(clock(frame))[metric].astype(float).tolist()
    if not values:
        return math.nan
    k = max(1, math.ceil(share * len(values)))
    part = values[:k] if over == "first" else values[-k:]
    return math.fsum(part) / k


@dataclass
class Outcome:
    """One test's result: its statistic, the verdict, and the words for the tables."""

    verdict: str
    ours: str
    paper: str
    ratio: str = ""
    note: str = ""
    beyond_paper: bool = False
    what: str = ""


def fmt(x: float, signed: bool = False) -> str:
    """A level to three decimals (signed for a difference); a dash for none."""
    if math.isnan(x):
        return "—"
    return f"{x:+.3f}" if signed else f"{x:.3f}"


def interval_text(interval: Interval, signed: bool = False) -> str:
    """An interval as ``mean [low, high] (n=N)``."""
    text = fmt(interval.mean, signed)
    if not math.isnan(interval.low):
        text += f" [{fmt(interval.low, signed)}, {fmt(interval.high, signed)}]"
    return f"{text} (n={interval.n})"


class Levels:
    """Per (scenario, label): each seed's level, and the runs' ceiling, from the run files."""

    def __init__(self, directory: Path, runs_of: Sequence[Mapping[str, Any]]) -> None:
        self.directory = directory
        self.entries = {(r["scenario"], r["label"]): r for r in runs_of}
        self._sets: dict[str, RunSet | None] = {}

    def runset(self, root: str) -> RunSet | None:
        """The runs of the folder ``root`` (None if it holds none that load)."""
        if root not in self._sets:
            try:
                self._sets[root] = load_runs([self.directory / root])
            except ReportError:
                self._sets[root] = None
        return self._sets[root]

    def series(self, scenario: str, label: str) -> pd.DataFrame:
        """The time series of ``label``'s runs on ``scenario``, over its seeds."""
        entry = self.entries[scenario, label]
        runs = self.runset(entry["root"])
        if runs is None or runs.timeseries.empty:
            return pd.DataFrame()
        ts = runs.timeseries
        frame = ts[(ts["scenario"] == scenario) & (ts["dispatcher"] == entry["dispatcher"])]
        return frame[frame["seed"].isin(entry["seeds"])]

    def per_seed(
        self, scenario: str, label: str, metric: str, over: str, share: float
    ) -> dict[int, float]:
        """Each seed's level of ``metric`` (``level``)."""
        frame = self.series(scenario, label)
        if frame.empty or metric not in frame:
            return {}
        return {
            int(seed): level(group, metric, over, share) for seed, group in frame.groupby("seed")
        }

    def served(self, scenario: str, label: str) -> tuple[list[float], list[int]]:
        """Per part type, the mean over seeds of its served share in the last 10 % of the
        windows, and the types underserved there on some seed (``reports.mix``)."""
        frame = self.series(scenario, label)
        if frame.empty:
            return [], []
        per_seed = [served_over_last(group, 0.1) for _, group in frame.groupby("seed")]
        per_seed = [p for p in per_seed if p[0]]
        if not per_seed:
            return [], []
        n = len(per_seed[0][0])
        means = [
            float(np.nanmean([p[0][i] for p in per_seed])) if per_seed else math.nan
            for i in range(n)
        ]
        under = sorted({t for p in per_seed for t in p[1]})
        return means, under

    def records(self, root: str) -> list[dict[str, Any]]:
        """The ``summary.json`` of every finished run in ``root``."""
        runs = self.runset(root)
        return runs.records if runs is not None else []

    def ceiling(self, scenario: str, label: str) -> float:
        """The mean throughput bound of ``label``'s runs on ``scenario``."""
        entry = self.entries[scenario, label]
        runs = self.runset(entry["root"])
        if runs is None:
            return math.nan
        s = runs.summaries
        rows = s[(s["scenario"] == scenario) & (s["dispatcher"] == entry["dispatcher"])]
        return float(rows["bound_per_min"].mean()) if len(rows) else math.nan


def _what(test: Mapping[str, Any]) -> str:
    span = f"{test['over']} {test['share']:.0%} of the windows"
    return f"{test['metric']}, {span}"


def _qualifier(test: Mapping[str, Any], *, scenarios: int) -> str:
    """What tells a test's figure from its neighbours' in the summary: the scenario when the
    experiment runs several, the metric when it is not the plant's throughput."""
    parts = [test["scenario"]] if scenarios > 1 else []
    if test["metric"] != "throughput_per_min":
        parts.append(test["metric"])
    return ", ".join(parts) + ": " if parts else ""


def evaluate(test: Mapping[str, Any], levels: Levels, *, scenarios: int = 1) -> Outcome:
    """The verdict of one test (see the module docstring); ``scenarios``: how many scenarios
    its experiment runs (its figure then names the test's)."""
    scenario, kind, a, b = test["scenario"], test["kind"], test["a"], test["b"]
    args = (test["metric"], test["over"], test["share"])
    ours_a = levels.per_seed(scenario, a, *args)
    what = _what(test)
    qualifier = _qualifier(test, scenarios=scenarios)
    beyond = bool(test.get("beyond_paper"))
    if kind == "value":
        interval = t_interval([ours_a[s] for s in sorted(ours_a)])
        paper = float(test["paper"])
        ratio = interval.mean / paper if paper else math.nan
        note = ""
        bound = levels.ceiling(scenario, a) if test["metric"] == "throughput_per_min" else math.nan
        if math.isfinite(bound) and paper > bound:
            note = (
                f"the paper's {paper:g} exceeds this scenario's ceiling {bound:.3f}/min: "
                "it cannot hold under the stated parameters"
            )
        if interval.n < 2:
            verdict = INCONCLUSIVE
        elif interval.low <= paper <= interval.high:
            verdict = REPRODUCED
        else:
            verdict = CONTRADICTED
        return Outcome(
            verdict,
            f"{qualifier}{a}: {interval_text(interval)}",
            f"{paper:g}",
            f"{ratio:.3g}",
            note,
            beyond,
            what,
        )
    ours_b = levels.per_seed(scenario, b, *args)
    diff = paired_difference(ours_a, ours_b)
    relation = {"greater": ">", "lower": "<", "not-greater": "≤"}[kind]
    claimed = f"{a} {relation} {b}"
    ours = f"{qualifier}{a} − {b}: {interval_text(diff, signed=True)}"
    if diff.n < 2 or math.isnan(diff.low):
        return Outcome(
            INCONCLUSIVE,
            ours,
            claimed,
            note="fewer than two common seeds",
            beyond_paper=beyond,
            what=what,
        )
    if kind == "greater":
        verdict = REPRODUCED if diff.low > 0 else CONTRADICTED if diff.high < 0 else INCONCLUSIVE
    elif kind == "lower":
        verdict = REPRODUCED if diff.high < 0 else CONTRADICTED if diff.low > 0 else INCONCLUSIVE
    else:
        base = t_interval([ours_b[s] for s in sorted(ours_b)]).mean
        margin = float(test["margin"]) * abs(base)
        if diff.low > 0:
            verdict = CONTRADICTED
        elif diff.high <= margin:
            verdict = REPRODUCED
        else:
            verdict = INCONCLUSIVE
        claimed += f" (margin {margin:.3f})"
    return Outcome(verdict, ours, claimed, beyond_paper=beyond, what=what)


def combine(verdicts: Sequence[str]) -> str:
    """A claim's verdict from its tests' (beyond-the-paper tests left out by the caller)."""
    if not verdicts:
        return INCONCLUSIVE
    if CONTRADICTED in verdicts:
        return CONTRADICTED
    if all(v == REPRODUCED for v in verdicts):
        return REPRODUCED
    return INCONCLUSIVE


def ordering(
    runs: Sequence[Mapping[str, Any]], levels: Levels, metric: str, lower_is_better: bool
) -> str:
    """The dispatchers of each scenario by level, best first; ``>`` where the paired interval
    of the two neighbours excludes 0, ``≈`` where it does not."""
    parts = []
    sign_of = -1.0 if not lower_is_better else 1.0
    for scenario in dict.fromkeys(run["scenario"] for run in runs):
        per = {
            run["label"]: levels.per_seed(scenario, run["label"], metric, "last", 0.1)
            for run in runs
            if run["scenario"] == scenario
        }
        means = {k: t_interval(list(v.values())).mean for k, v in per.items() if v}
        ranked = sorted(means, key=lambda k: sign_of * means[k])
        if not ranked:
            continue
        text = f"{ranked[0]} ({means[ranked[0]]:.3f})"
        for upper, lower in itertools.pairwise(ranked):
            sign = ">" if paired_difference(per[upper], per[lower]).excludes(0.0) else "≈"
            text += f" {sign} {lower} ({means[lower]:.3f})"
        parts.append(f"{scenario}: {text}")
    return (
        f"Ordering by {metric} (last 10% of windows), best first: > where the paired 95% "
        "interval of the neighbours excludes 0, ≈ where not. " + "; ".join(parts) + "."
    )
