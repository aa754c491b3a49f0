"""The reproduction report: for every claim of the paper, its words beside what we measure.

Reads only ``DIR/reproduction.json`` (the plan ``fms-bench reproduce`` writes: definitions,
run folders, counts) and the run files under ``DIR/runs/``. Writes ``DIR/reproduction.html``
(self-contained, as ``report.html``) and ``DIR/reproduction.md`` with ``DIR/figures/``.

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
inconclusive; tests marked beyond the paper are shown and not counted. A quick run's verdicts
are marked "(quick)". An experiment whose testbed this installation lacks is listed as "not
yet runnable" with the reason. Counts: reproduced if ours equals the paper's, else
contradicted, with the ratio.
"""

from __future__ import annotations

import itertools
import json
import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fms.files import write_atomic
from fms.loader import RENAMED_TESTBEDS
from reports import ReportError
from reports.build import provenance_tables
from reports.document import (
    Figure,
    Report,
    Section,
    Table,
    shown_argument,
    to_html,
    to_markdown,
)
from reports.figures import Palette, learning_curves, save, smoothing_windows
from reports.measures import declared_curve, declared_curves, measure_curves
from reports.mix import UNSERVED, UNSERVED_NOTE, served_over_last, shares_cell
from reports.runs import RunSet, load_runs
from reports.stats import CONFIDENCE, Interval, paired_difference, t_interval

COUNT_DOCS = {
    "plant": "docs/model.md section 9",
    "taxi": "docs/testbeds.md section 6",
    "trash": "docs/trash.md sections 2 and 5",
}
"""Where each testbed's counts are explained."""


def _testbed(definition: Mapping[str, Any]) -> str:
    """An experiment definition's testbed (a plan written under the plant's old name, the
    plant's)."""
    name = str(definition.get("testbed", "plant"))
    return RENAMED_TESTBEDS.get(name, name)


PLAN_FILE = "reproduction.json"
LOWER_IS_BETTER = frozenset({"mean_wait_steps", "steps", "flow_time_mean_s", "wip"})
"""Time-series metrics where less is better (the ordering lists the best first)."""
REPRODUCED, CONTRADICTED, INCONCLUSIVE, NOT_RUNNABLE = (
    "reproduced",
    "contradicted",
    "inconclusive",
    "not yet runnable",
)


def read_plan(directory: Path) -> dict[str, Any]:
    """The plan in ``directory``.

    Raises:
        ReportError: no readable ``reproduction.json`` there.
    """
    path = directory / PLAN_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ReportError(f"{path}: no reproduction plan ({error})") from None
    if not isinstance(data, dict) or "experiments" not in data:
        raise ReportError(f"{path}: not a reproduction plan")
    return data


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


def _fmt(x: float, signed: bool = False) -> str:
    if math.isnan(x):
        return "—"
    return f"{x:+.3f}" if signed else f"{x:.3f}"


def _ci(interval: Interval, signed: bool = False) -> str:
    text = _fmt(interval.mean, signed)
    if not math.isnan(interval.low):
        text += f" [{_fmt(interval.low, signed)}, {_fmt(interval.high, signed)}]"
    return f"{text} (n={interval.n})"


class _Levels:
    """Per (scenario, label): each seed's level, and the runs' ceiling, from the run files."""

    def __init__(self, directory: Path, runs_of: Sequence[Mapping[str, Any]]) -> None:
        self.directory = directory
        self.entries = {(r["scenario"], r["label"]): r for r in runs_of}
        self._sets: dict[str, RunSet | None] = {}

    def runset(self, root: str) -> RunSet | None:
        if root not in self._sets:
            try:
                self._sets[root] = load_runs([self.directory / root])
            except ReportError:
                self._sets[root] = None
        return self._sets[root]

    def series(self, scenario: str, label: str) -> pd.DataFrame:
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


def evaluate(test: Mapping[str, Any], levels: _Levels, *, scenarios: int = 1) -> Outcome:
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
            f"{qualifier}{a}: {_ci(interval)}",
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
    ours = f"{qualifier}{a} − {b}: {_ci(diff, signed=True)}"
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


def _ordering(
    runs: Sequence[Mapping[str, Any]], levels: _Levels, metric: str, lower_is_better: bool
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


def _commands(entry: Mapping[str, Any], quick: bool) -> list[str]:
    definition = entry["definition"]
    lines = [
        shlex.join(
            ["fms-bench", "reproduce", "--only", definition["name"]]
            + (["--quick"] if quick else [])
            + ["--out", "DIR"]
        )
    ]
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for run in entry["runs"]:
        key = (run["scenario"], run["root"], json.dumps(run["kwargs"], sort_keys=True))
        groups.setdefault(key, []).append(run)
    for (scenario, _, _), runs in groups.items():
        args = ["fms-bench", "run", "--scenario", scenario]
        for run in runs:
            args += ["--dispatcher", run["dispatcher"]]
        first = runs[0]
        args += ["--seeds", str(len(first["seeds"])), "--horizon", f"{first['horizon_s']:g}"]
        for key, value in first["kwargs"].items():
            args += ["--set", f"{key}={json.dumps(value)}"]
        lines.append(shlex.join(args))
    return lines


def _section(
    entry: Mapping[str, Any], levels: _Levels, figures: Path, quick: bool
) -> tuple[Section, str, list[Outcome]]:
    definition = entry["definition"]
    name = definition["name"]
    figure = definition.get("figure") or "—"
    title = f"{name}: {definition['title']}"
    section = Section(title=title)
    section.intro.append(
        f"Claim ({figure}, Section {definition.get('section', '')}): “{definition['claim']}”"
    )
    if definition.get("note"):
        section.intro.append(definition["note"])
    if not entry["runnable"]:
        section.intro.append(f"Not yet runnable: {entry['reason']}.")
        planned = [
            f"{g['scenario']}: {', '.join(g['dispatchers'])}"
            + (f" with {g['settings']}" if g.get("settings") else "")
            for g in definition["runs"]
        ]
        if planned:
            section.intro.append(
                f"Runs it needs: {'; '.join(planned)}; {definition['seeds']} seeds, horizon "
                f"{definition['horizon_s']:g}" + (" s." if _testbed(definition) == "plant" else ".")
            )
        return section, NOT_RUNNABLE, []
    if entry["counts"]:
        rows = []
        verdicts = []
        for row in entry["counts"]:
            verdict = REPRODUCED if row["ours"] == row["paper"] else CONTRADICTED
            verdicts.append(verdict)
            rows.append(
                [
                    row["name"],
                    f"{row['paper_text']} = {row['paper']:,}",
                    f"{row['ours']:,}",
                    f"{row['ratio']:.3g}",
                    verdict,
                ]
            )
        section.tables.append(
            (
                "Counts",
                Table(
                    ["count", "paper", "ours", "ratio", "verdict"],
                    rows,
                    f"Ours from the learners' own abstractions on scenario "
                    f"{entry['counts'][0]['scenario']} "
                    f"({COUNT_DOCS.get(_testbed(definition), 'docs/testbeds.md')}).",
                ),
            )
        )
        verdict = combine(verdicts)
        return section, verdict, []
    runs = entry["runs"]
    seeds = runs[0]["seeds"] if runs else []
    unit = runs[0].get("horizon_unit", "s") if runs else "s"
    plant = unit == "s"
    section.intro.append(
        f"Runs: {len(seeds)} seeds (1..{len(seeds)}, common to every dispatcher), "
        f"{entry['horizon_s']:g} {'simulated s' if plant else unit} each"
        + (" (quick: reduced seeds and horizon)" if quick else "")
        + "; learners, if any, learn online from the start, as the paper plots them."
    )
    n_scenarios = len({run["scenario"] for run in runs})
    outcomes = [evaluate(test, levels, scenarios=n_scenarios) for test in definition["tests"]]
    rows = []
    for test, outcome in zip(definition["tests"], outcomes, strict=True):
        mark = " (quick)" if quick else ""
        rows.append(
            [
                test.get("claim") or "the claim",
                outcome.what,
                outcome.ours,
                outcome.paper,
                outcome.ratio or "—",
                outcome.verdict + mark + (" (beyond the paper)" if outcome.beyond_paper else ""),
                outcome.note,
            ]
        )
    section.tables.append(
        (
            "Tests",
            Table(
                ["test", "statistic", "ours (95% t-interval)", "paper", "ratio", "verdict", "note"],
                rows,
                "Paired differences over common seeds ("
                + (
                    "same arrivals, part types and assembly times for every dispatcher"
                    if plant
                    else "the same seed gives every dispatcher the same random streams"
                )
                + f"); {CONFIDENCE:.0%} two-sided Student-t intervals.",
            ),
        )
    )
    metrics = list(
        dict.fromkeys(t.get("metric", "throughput_per_min") for t in definition["tests"])
    )
    context = tuple(definition.get("context") or ())
    for k, metric in enumerate(metrics or ["throughput_per_min"]):
        shown = context if k == 0 else ()
        _levels_table(section, runs, levels, metric, titled=len(metrics) > 1, context=shown)
    if "throughput_per_min" in metrics:
        _throughput_figures(section, runs, levels, figures, name, figure)
    for metric in metrics:
        if metric != "throughput_per_min":
            _metric_figures(section, runs, levels, figures, name, figure, metric)
    section.tables.append(
        (
            "Commands to re-run it",
            Table(["command"], [[c] for c in _commands(entry, quick)], "DIR: any new folder."),
        )
    )
    verdict = combine([o.verdict for o in outcomes if not o.beyond_paper])
    return section, verdict, outcomes


def _levels_table(
    section: Section,
    runs: Sequence[Mapping[str, Any]],
    levels: _Levels,
    metric: str,
    *,
    titled: bool,
    context: Sequence[str] = (),
) -> None:
    """Each dispatcher's level of ``metric`` (with the ceiling, and the seeds that stopped,
    for the plant's throughput; the ``context`` columns' levels beside it), and the
    ordering, into ``section``."""
    throughput = metric == "throughput_per_min"
    level_rows = []
    served_types: list[tuple[str, str, list[float], list[int]]] = []
    for run in runs:
        per = levels.per_seed(run["scenario"], run["label"], metric, "last", 0.1)
        interval = t_interval([per[s] for s in sorted(per)])
        row = [run["label"], run["scenario"], _ci(interval)]
        if throughput:
            bound = levels.ceiling(run["scenario"], run["label"])
            share = interval.mean / bound if bound else math.nan
            shares, under = levels.served(run["scenario"], run["label"])
            stopped = sum(1 for value in per.values() if value == 0.0)
            row += [
                _fmt(bound),
                "—" if math.isnan(share) else f"{share:.1%}",
                f"{stopped} of {len(per)}",
                shares_cell(shares, under),
            ]
            if shares:
                served_types.append((run["label"], run["scenario"], shares, under))
        for column in context:
            values = levels.per_seed(run["scenario"], run["label"], column, "last", 0.1)
            finite = [values[s] for s in sorted(values) if math.isfinite(values[s])]
            row.append(_fmt(t_interval(finite).mean) if finite else "—")
        level_rows.append(row)
    section.intro.append(_ordering(runs, levels, metric, metric in LOWER_IS_BETTER))
    if served_types:
        section.intro.append(_served_sentence(served_types))
    header = ["dispatcher", "scenario", f"{metric}, last 10% of windows"]
    note = "A level is the mean of a run's last tenth of time-series rows."
    if throughput:
        header += ["ceiling", "share", "seeds stopped", "served mix, last 10% of windows"]
        note = (
            "The ceiling is the scenario's throughput bound for the AGVs the dispatcher "
            "works with, whatever the mix (docs/model.md section 8): the paper's measure, "
            "kept here because these experiments reproduce its claims. Seeds stopped: runs "
            "that deliver nothing in their last tenth, a locked shop. " + UNSERVED_NOTE
        )
    if context:
        header += list(context)
        note += (
            f" {', '.join(context)}: the mean over seeds of each run's last tenth of "
            "time-series rows, as the level."
        )
    title = f"Levels: {metric}" if titled else "Levels"
    section.tables.append((title, Table(header, level_rows, note)))


def _served_sentence(served: Sequence[tuple[str, str, list[float], list[int]]]) -> str:
    """Which part types each dispatcher serves, in words."""
    parts = []
    for label, scenario, shares, under in served:
        served_types = [i + 1 for i, x in enumerate(shares) if i + 1 not in under]
        if not under:
            what = "every part type"
        elif served_types:
            what = "type " + ", ".join(map(str, served_types)) + f" ({UNSERVED} leaves "
            what += ", ".join(map(str, under)) + " underserved)"
        else:
            what = "no part type"
        parts.append(f"{label} on {scenario}: {what}")
    return (
        "Part types served in the last 10 % of the windows (a type is underserved below half "
        "the overall share of arrivals delivered): " + "; ".join(parts) + "."
    )


def _frames(
    runs: Sequence[Mapping[str, Any]], levels: _Levels, scenario: str
) -> tuple[pd.DataFrame, list[str]]:
    """The time series of ``scenario``'s runs, labelled as the tests name them."""
    frames = []
    labels = []
    for run in runs:
        if run["scenario"] != scenario:
            continue
        frame = levels.series(scenario, run["label"])
        if frame.empty:
            continue
        frames.append(frame.assign(dispatcher=run["label"]))
        labels.append(run["label"])
    if not frames:
        return pd.DataFrame(), []
    return pd.concat(frames, ignore_index=True), labels


def _throughput_figures(
    section: Section,
    runs: Sequence[Mapping[str, Any]],
    levels: _Levels,
    figures: Path,
    name: str,
    figure: str,
) -> None:
    for scenario in dict.fromkeys(run["scenario"] for run in runs):
        series, labels = _frames(runs, levels, scenario)
        if not labels:
            continue
        n_windows = int(series.groupby(["dispatcher", "seed"]).size().max())
        smooth = smoothing_windows(n_windows)
        ceiling = max(levels.ceiling(scenario, label) for label in labels)
        fig = learning_curves(
            series,
            scenario=scenario,
            dispatchers=labels,
            palette=Palette(labels),
            ceiling=ceiling,
            warmup_s=None,
            smooth=smooth,
        )
        path = figures / f"{name}-{scenario}.png"
        save(fig, path)
        section.figures.append(
            Figure(
                path,
                f"{figure}: throughput against simulated time, mean over seeds with its "
                f"{CONFIDENCE:.0%} band, each seed smoothed over {smooth} window(s), "
                "as the paper draws its learning curves.",
            )
        )


def _metric_figures(
    section: Section,
    runs: Sequence[Mapping[str, Any]],
    levels: _Levels,
    figures: Path,
    name: str,
    figure: str,
    metric: str,
) -> None:
    """Another testbed's ``metric`` per scenario: against the x its runs declare for it
    (the trash task's steps against the episode, log scale, as Figure 3), else against the
    run's clock (the taxi's throughput and waiting time against steps, as Figures 13-16)."""
    for scenario in dict.fromkeys(run["scenario"] for run in runs):
        series, labels = _frames(runs, levels, scenario)
        if not labels or metric not in series:
            continue
        records = [r for root in {run["root"] for run in runs} for r in levels.records(root)]
        declared = [c for c in declared_curves(records, scenario) if c["y"] == metric]
        palette = Palette(labels)
        slug = f"{name}-{scenario}-{metric}"
        if declared and declared[0]["x"] in series:
            x, log = declared[0]["x"], bool(declared[0].get("log"))
            fig, widest = declared_curve(
                series,
                x=x,
                y=metric,
                log=log,
                dispatchers=labels,
                palette=palette,
                scenario=scenario,
            )
            caption = (
                f"{figure}: {metric} against {x}{', log scale' if log else ''}, each seed's "
                f"rolling mean over up to {widest} {x}s, then the mean over seeds with its "
                f"{CONFIDENCE:.0%} band, as the paper draws it."
            )
        else:
            clock_column = clock(series)
            fig = measure_curves(
                series,
                clock=clock_column,
                measure=metric,
                dispatchers=labels,
                palette=palette,
                scenario=scenario,
            )
            caption = (
                f"{figure}: {metric} per time-series window against {clock_column}, mean "
                f"over seeds with its {CONFIDENCE:.0%} band, as the paper draws it."
            )
        path = figures / f"{slug}.png"
        save(fig, path)
        section.figures.append(Figure(path, caption))


def write_reproduction(directory: Path) -> Path:
    """Write ``reproduction.html`` and ``reproduction.md`` into ``directory``; the HTML path.

    Raises:
        ReportError: no plan in ``directory``.
    """
    plan = read_plan(directory)
    quick = bool(plan.get("quick"))
    figures = directory / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    all_runs = [run for entry in plan["experiments"] for run in entry["runs"]]
    summary_rows = []
    sections: list[Section] = []
    for entry in plan["experiments"]:
        levels = _Levels(directory, entry["runs"])
        section, verdict, outcomes = _section(entry, levels, figures, quick)
        definition = entry["definition"]
        paper_tests = [o for o in outcomes if not o.beyond_paper]
        if entry["counts"]:
            ours = "; ".join(f"{r['name']} {r['ours']:,}" for r in entry["counts"])
            paper = "; ".join(f"{r['name']} {r['paper']:,}" for r in entry["counts"])
        else:
            ours = (
                "; ".join(
                    o.ours
                    + (f", ratio to the paper's {o.ratio}" if o.ratio else "")
                    + (f" ({o.note})" if o.note else "")
                    for o in paper_tests
                )
                or "—"
            )
            paper = "; ".join(o.paper for o in paper_tests) or "—"
        marked = quick and verdict != NOT_RUNNABLE and not entry["counts"]
        shown = verdict + (" (quick)" if marked else "")
        summary_rows.append(
            [
                definition["name"],
                definition["title"],
                definition.get("figure") or "—",
                shown,
                ours,
                paper,
            ]
        )
        sections.append(section)
    summary = Section(title="Summary")
    summary.tables.append(
        (
            "Claims",
            Table(
                ["experiment", "claim", "figure", "verdict", "our figure", "the paper's figure"],
                summary_rows,
                "Verdicts from 95% paired t-intervals over common seeds (see each section).",
            ),
        )
    )
    roots = sorted(
        {directory / run["root"] for run in all_runs if (directory / run["root"]).is_dir()}
    )
    provenance: list[tuple[str, Table]] = []
    if roots:
        try:
            # The same run in two variant folders is expected here, not a duplicate to list.
            provenance = [
                (name, table)
                for name, table in provenance_tables(load_runs(roots), directory)
                if name != "Left out"
            ]
        except ReportError:
            provenance = []
    generated = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    command = [shown_argument(str(a), directory) for a in plan.get("command") or ["fms-bench"]]
    header = [
        "Every experiment of Ghavamzadeh, Mahadevan & Makar, “Hierarchical Multi-Agent "
        "Reinforcement Learning”, re-run claim by claim; made by "
        f"`{shlex.join(command)}` (DIR: this folder), generated "
        f"{generated} from the run files alone.",
    ]
    if quick:
        header.append(
            "QUICK RUN: reduced seeds and horizons, for checking the machinery; every verdict "
            "is marked (quick) and is not the reproduction's."
        )
    report = Report(
        title="fms-bench reproduction of the paper",
        header=header,
        failures=None,
        sections=[summary, *sections],
        provenance=provenance,
        scenario_toml={},
    )
    write_atomic(directory / "reproduction.md", to_markdown(report, directory))
    path = directory / "reproduction.html"
    write_atomic(path, to_html(report))
    return path
