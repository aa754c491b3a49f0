"""The reproduction report: for every claim of the paper, its words beside what we measure.

Reads only ``DIR/reproduction.json`` (the plan ``fms-bench reproduce`` writes: definitions,
run folders, counts) and the run files under ``DIR/runs/``. Writes ``DIR/reproduction.html``
(self-contained, as ``report.html``) and ``DIR/reproduction.md`` with ``DIR/figures/``.

The verdicts, per test and per claim, are ``reports.verdicts``'s. A quick run's verdicts
are marked "(quick)". An experiment whose testbed this installation lacks is listed as "not
yet runnable" with the reason. Counts: reproduced if ours equals the paper's, else
contradicted, with the ratio.
"""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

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
from reports.mix import UNSERVED, UNSERVED_NOTE, shares_cell
from reports.runs import load_runs
from reports.stats import CONFIDENCE, t_interval
from reports.verdicts import (
    CONTRADICTED,
    LOWER_IS_BETTER,
    NOT_RUNNABLE,
    REPRODUCED,
    Levels,
    Outcome,
    clock,
    combine,
    evaluate,
    fmt,
    interval_text,
    ordering,
)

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
    entry: Mapping[str, Any], levels: Levels, figures: Path, quick: bool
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
    levels: Levels,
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
        row = [run["label"], run["scenario"], interval_text(interval)]
        if throughput:
            bound = levels.ceiling(run["scenario"], run["label"])
            share = interval.mean / bound if bound else math.nan
            shares, under = levels.served(run["scenario"], run["label"])
            stopped = sum(1 for value in per.values() if value == 0.0)
            row += [
                fmt(bound),
                "—" if math.isnan(share) else f"{share:.1%}",
                f"{stopped} of {len(per)}",
                shares_cell(shares, under),
            ]
            if shares:
                served_types.append((run["label"], run["scenario"], shares, under))
        for column in context:
            values = levels.per_seed(run["scenario"], run["label"], column, "last", 0.1)
            finite = [values[s] for s in sorted(values) if math.isfinite(values[s])]
            row.append(fmt(t_interval(finite).mean) if finite else "—")
        level_rows.append(row)
    section.intro.append(ordering(runs, levels, metric, metric in LOWER_IS_BETTER))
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
    runs: Sequence[Mapping[str, Any]], levels: Levels, scenario: str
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
    levels: Levels,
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
    levels: Levels,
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
        levels = Levels(directory, entry["runs"])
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

