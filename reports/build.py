"""Assembling the report: tables per scenario, figures, provenance; HTML and Markdown.

``report.html`` is one self-contained file: the figures are embedded as base64 PNG data
URIs (a traced run's animation as a GIF one), the CSS is inline, and there are no scripts,
fonts or links to anything outside it, so it opens offline and can be mailed. ``report.md``
has the same tables and links to ``figures/*.png`` (and ``*.gif``).
"""

from __future__ import annotations

import math
import re
import shlex
import warnings
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from fms.files import write_atomic
from fms.layout import Layout, LayoutError, load_layout
from fms.metrics import HIGHER_IS_BETTER
from fms.scenario import ScenarioError, load_scenario
from reports import ReportError
from reports.document import (
    Figure,
    Report,
    Section,
    Table,
    format_interval,
    format_number,
    format_share,
    shown_argument,
    shown_path,
    shown_toml,
    slug,
    to_html,
    to_markdown,
)
from reports.evaluation import protocol_sections
from reports.figures import (
    Palette,
    learning_curves,
    plant_heat,
    save,
    smoothing_windows,
    training_curves,
    training_curves_of,
    welch_plot,
)
from reports.measures import (
    declared_curve_figures,
    measure_figures,
    measures_table,
    testbed_of,
)
from reports.mix import SCORE_HEADERS, UNSERVED_NOTE, mix_cell, unserved_mark
from reports.plateau import plateau_table
from reports.routes import routes_figure
from reports.runs import RunSet, load_runs
from reports.stats import CONFIDENCE, paired_difference, t_interval

if TYPE_CHECKING:
    from matplotlib.figure import Figure as PlotFigure

BEST = "★"
"""Marks the best dispatcher of a scenario (highest mean throughput)."""


def _name(dispatcher: str) -> str:
    return re.sub(r"-v\d+$", "", dispatcher)


def _pick_baseline(runs: RunSet, baseline: str | None) -> str:
    dispatchers = runs.dispatchers()
    if not dispatchers:
        return ""
    if baseline is None:
        return next((d for d in dispatchers if _name(d) == "nsf"), dispatchers[0])
    for d in dispatchers:
        if baseline in (d, _name(d)):
            return d
    raise ReportError(
        f"--baseline {baseline!r}: no runs of that dispatcher (dispatchers in these runs: "
        f"{', '.join(dispatchers)})"
    )


def _mean(frame: pd.DataFrame, column: str) -> float:
    values = frame[column].dropna()
    return float(values.mean()) if len(values) else math.nan


GROWS = "‡"
"""Marks a measure that grows with the horizon on the scenario at hand."""


def comparison_table(runs: RunSet, scenario: str, baseline: str) -> Table:
    """Per dispatcher: the scenario's score (mean, t-interval) and its share of the bound, the
    served mix, raw throughput and its share of the ceiling, flow time, WIP, AGV
    utilisation, seeds; the best marked; the paired score difference from ``baseline`` and
    from the best rule."""
    frame = runs.summaries[runs.summaries["scenario"] == scenario]
    dispatchers = runs.dispatchers(scenario)
    names = frame["score_name"].dropna() if "score_name" in frame else pd.Series(dtype=object)
    score_name = str(names.iloc[0]) if len(names) else "throughput"
    higher = HIGHER_IS_BETTER.get(score_name, True)
    # Runs written before summaries carried a score rank by raw throughput, as they did.
    column = "score" if frame["score"].notna().any() else "throughput_per_min"
    per_seed = {
        d: {
            int(seed): float(value)
            for seed, value in zip(
                frame.loc[frame["dispatcher"] == d, "seed"],
                frame.loc[frame["dispatcher"] == d, column],
                strict=True,
            )
            if not math.isnan(float(value))
        }
        for d in dispatchers
    }
    intervals = {d: t_interval(list(per_seed[d].values())) for d in dispatchers}
    means = [iv.mean for iv in intervals.values() if not math.isnan(iv.mean)]
    best = (max if higher else min)(means, default=math.nan)
    has_baseline = baseline in dispatchers
    # The best rule (summary.json's dispatcher_family): what learners and plugins must beat.
    families = {str(r.get("dispatcher")): r.get("dispatcher_family") for r in runs.records}
    records = {
        d: [r for r in runs.records if r.get("scenario") == scenario and r.get("dispatcher") == d]
        for d in dispatchers
    }
    rules = [d for d in dispatchers if families.get(d) == "rule" and per_seed[d]]
    sign = 1.0 if higher else -1.0
    best_rule = max(rules, key=lambda d: sign * intervals[d].mean) if rules else None
    vs_best_rule = best_rule is not None and best_rule != baseline
    level = f"{CONFIDENCE:.0%}"
    # A scenario scored by throughput is overloaded or fleet-bound: parts pile up in the
    # warehouse, so flow time and WIP grow with the horizon (docs/model.md §7.2).
    grows = score_name == "throughput"
    growing = f" {GROWS}" if grows else ""
    score_header = (
        SCORE_HEADERS.get(score_name, "score") if column == "score" else ("throughput /min")
    )
    header = [
        "dispatcher",
        "seeds",
        f"{score_header}, mean [{level} CI]",
        "share of bound",
        "served mix",
        "throughput /min (all types)",
        "share of ceiling",
        f"flow time (s){growing}",
        f"WIP (items){growing}",
        "AGV utilisation",
    ]
    if has_baseline:
        header += [f"Δ score vs {baseline} [{level} CI]", "pairs"]
    if vs_best_rule:
        header += [f"Δ score vs best rule {best_rule} [{level} CI]"]
    rows = []
    for d in dispatchers:
        sub = frame[frame["dispatcher"] == d]
        iv = intervals[d]
        mark = f" {BEST}" if iv.mean == best else ""
        bound = _mean(sub, "score_bound")
        if math.isnan(bound) or math.isnan(iv.mean) or iv.mean == 0:
            share = math.nan
        else:
            share = iv.mean / bound if higher else bound / iv.mean
        row = [
            f"{d}{mark}{unserved_mark(records[d])}",
            str(iv.n),
            format_interval(iv, 1 if score_name == "flow_time" else 3),
            format_share(share),
            mix_cell(records[d]),
            format_number(_mean(sub, "throughput_per_min")),
            format_share(_mean(sub, "share_of_bound")),
            format_number(_mean(sub, "flow_time_mean_s"), 1),
            format_number(_mean(sub, "wip_mean"), 2),
            format_share(_mean(sub, "agv_utilisation")),
        ]
        digits = 1 if score_name == "flow_time" else 3
        if has_baseline:
            if d == baseline:
                row += ["(baseline) (best rule)" if d == best_rule else "(baseline)", ""]
            else:
                diff = paired_difference(per_seed[d], per_seed[baseline])
                flag = " *" if diff.excludes(0.0) else ""
                row += [format_interval(diff, digits, signed=True) + flag, str(diff.n)]
        if vs_best_rule and best_rule is not None:
            if d == best_rule:
                row.append("(best rule)")
            else:
                diff = paired_difference(per_seed[d], per_seed[best_rule])
                row.append(
                    format_interval(diff, digits, signed=True)
                    + (" *" if diff.excludes(0.0) else "")
                )
        rows.append(row)
    better = "highest" if higher else "lowest"
    note = (
        f"{BEST} {better} mean score. The score is the scenario's (docs/model.md §7.2): "
        + (
            "the demanded mix delivered per minute, that is the window's arrivals times the "
            "worst-served part type's share of its own arrivals delivered (credited as in "
            "§7.1), so a dispatcher that abandons a part type scores 0 however much it "
            "delivers of the others; its bound is the ceiling with every type in its demand "
            "share (§8.2). "
            if score_name == "throughput"
            else "the mean flow time by Little's law, lower is better; its share of the bound "
            "is the flow-time floor over it (§8.2). "
        )
        + f"Intervals are two-sided {level} Student-t intervals over seeds (none from a single "
        "seed). The throughput of all types counts every delivery after the warm-up, the "
        "paper's measure, and its share is of the ceiling whatever the mix (§8.2) of the AGVs "
        "the dispatcher works with (one for a single-agent learner). " + UNSERVED_NOTE
    )
    if bool((frame["share_of_bound"].astype(float) > 1.0).any()):
        note += (
            " A share of the ceiling above 100 % is not a dispatcher beating the ceiling: "
            "the raw throughput also counts assemblies of parts that waited since before the "
            "warm-up ended (a backlog drained inside the window), and the window's arrivals "
            "and assembly times vary around their means; the score leaves the backlog out."
        )
    if grows:
        note += (
            f" {GROWS} grows with the horizon: this scenario is scored by throughput because "
            "its warehouse fills without bound, so flow time and WIP depend on how long the "
            "run was; compare them only at equal horizons."
        )
    if has_baseline:
        note += (
            f" Δ is the mean paired score difference from {baseline} over the seeds both ran "
            "(common random numbers: seed i gives every dispatcher the same arrivals, part "
            f"types and assembly times); * marks an interval that excludes 0."
        )
    if best_rule is not None:
        note += (
            f" The best rule is the rule with the best mean score here ({best_rule}); "
            "every dispatcher's paired difference from it is shown"
            + ("." if vs_best_rule else " as the baseline's.")
        )
    return Table(header, rows, note)


def _flatten(data: Any, prefix: str = "") -> dict[str, float]:
    flat: dict[str, float] = {}
    if isinstance(data, dict):
        for key, value in data.items():
            flat.update(_flatten(value, f"{prefix}{key}."))
    elif isinstance(data, int | float) and not isinstance(data, bool):
        flat[prefix.rstrip(".")] = float(data)
    return flat


def stats_table(runs: RunSet, scenario: str) -> Table | None:
    """The numeric ``dispatcher_stats`` (learners' table entries, bytes...), mean over seeds."""
    collected: dict[str, list[dict[str, float]]] = {}
    for record in runs.records:
        if record.get("scenario") == scenario and isinstance(record.get("dispatcher_stats"), dict):
            collected.setdefault(str(record["dispatcher"]), []).append(
                _flatten(record["dispatcher_stats"])
            )
    if not collected:
        return None
    keys = list(dict.fromkeys(k for items in collected.values() for i in items for k in i))
    rows = []
    for d, items in collected.items():
        cells = [d, str(len(items))]
        for key in keys:
            values = [i[key] for i in items if key in i]
            if not values:
                cells.append("—")
                continue
            mean = math.fsum(values) / len(values)
            # Counts and bytes read best as integers; other statistics keep four decimals.
            whole = all(float(v).is_integer() for v in values)
            cells.append(f"{mean:,.0f}" if whole else format_number(mean, 4))
        rows.append(cells)
    return Table(["dispatcher", "seeds", *keys], rows, "Reported by the dispatchers' stats().")


def _layout_for(runs: RunSet, scenario: str) -> tuple[Layout | None, str]:
    path = runs.scenario_files.get(scenario)
    if path is None:
        return None, "no scenario.toml"
    try:
        return load_layout(load_scenario(path).layout), ""
    except (ScenarioError, LayoutError) as error:
        return None, str(error)


def _heat(runs: RunSet, scenario: str, layout: Layout) -> dict[str, dict[int, float]]:
    """Dispatcher -> node index -> mean share (%) of all AGV time spent at that node."""
    sums: dict[str, dict[int, float]] = {}
    counts: dict[str, int] = {}
    for record in runs.records:
        times = record.get("agv_node_time_s")
        if record.get("scenario") != scenario or not isinstance(times, dict):
            continue
        total = math.fsum(float(v) for v in times.values())
        if total <= 0:
            continue
        d = str(record["dispatcher"])
        target = sums.setdefault(d, {})
        counts[d] = counts.get(d, 0) + 1
        for node_id, seconds in times.items():
            try:
                node = layout.index(node_id)
            except LayoutError:
                continue
            target[node] = target.get(node, 0.0) + 100.0 * float(seconds) / total
    return {d: {k: v / counts[d] for k, v in nodes.items()} for d, nodes in sums.items()}


def scenario_section(
    runs: RunSet, scenario: str, baseline: str, palette: Palette, figures: Path
) -> Section:
    """Tables and figures of one scenario."""
    frame = runs.summaries[runs.summaries["scenario"] == scenario]
    section = Section(title=f"Scenario {scenario}")
    dispatchers = runs.dispatchers(scenario)
    if frame.empty:
        section.intro.append("No finished runs.")
        return section
    testbed = testbed_of(runs.records, scenario)
    if testbed != "plant":
        return _testbed_section(runs, scenario, testbed, section, palette, figures)
    horizons = sorted(set(frame["horizon_s"].dropna()))
    warmups = sorted(set(frame["warmup_s"].dropna()))
    # The whole fleet's ceiling: a single-agent learner's own bound is one AGV's.
    full = frame["bound_full_fleet_per_min"]
    ceiling = _mean(frame, "bound_full_fleet_per_min" if full.notna().any() else "bound_per_min")
    seeds = sorted(set(frame["seed"].astype(int)))
    section.intro.append(
        f"Horizon {', '.join(f'{h:g}' for h in horizons)} simulated s, warm-up "
        f"{', '.join(f'{w:g}' for w in warmups)} s (throughput counts deliveries after it), "
        f"throughput ceiling {ceiling:.3f} assemblies/min; {len(dispatchers)} dispatcher(s), "
        f"seeds {', '.join(map(str, seeds))}."
    )
    if len(horizons) > 1:
        section.intro.append(
            "Warning: these runs have different horizons; the figures below mix them."
        )
    section.tables.append(("Comparison", comparison_table(runs, scenario, baseline)))
    extra = stats_table(runs, scenario)
    if extra is not None:
        section.tables.append(("Dispatcher statistics", extra))
    stem = slug(scenario)
    series = runs.timeseries
    if not series.empty:
        series = series[series["scenario"] == scenario]
    if not series.empty:
        warmup = warmups[0] if warmups else None
        window = _window(runs, scenario)
        n_windows = int(series.groupby(["dispatcher", "seed"]).size().max())
        smooth = smoothing_windows(n_windows)

        def curves(smoothing: int) -> PlotFigure:
            return learning_curves(
                series,
                scenario=scenario,
                dispatchers=dispatchers,
                palette=palette,
                ceiling=ceiling,
                warmup_s=warmup,
                smooth=smoothing,
                window_s=window,
            )

        raw_path = figures / f"{stem}-learning-curves{'-raw' if smooth > 1 else ''}.png"
        save(curves(1), raw_path)
        band = (
            f"mean over seeds with its {CONFIDENCE:.0%} t-interval band; the dashed line is the "
            "ceiling. Rules give flat lines; a learner's rises as it learns."
        )
        raw = Figure(raw_path, f"Learning curves, raw: throughput per time-series window, {band}")
        if smooth > 1:
            path = figures / f"{stem}-learning-curves.png"
            save(curves(smooth), path)
            span = f" ({smooth * window:g} s of simulated time)" if window else ""
            section.figures.append(
                Figure(
                    path,
                    f"Learning curves: each seed's throughput as a rolling mean over {smooth} "
                    f"consecutive time-series windows{span} centred on each point, then the "
                    f"{band} The raw windows are below, on request.",
                    more=raw,
                    more_label=f"Raw windows (unsmoothed, {n_windows} per run)",
                )
            )
        else:
            section.figures.append(raw)
        learners = [
            str(record["dispatcher"])
            for record in runs.records
            if record.get("scenario") == scenario
            and record.get("dispatcher_family") == "learner"
            and not record.get("evaluation", False)
        ]
        plateau = plateau_table(
            series,
            list(dict.fromkeys(learners)),
            warmup_s=warmup or 0.0,
            horizon_s=max(horizons),
        )
        if plateau is not None:
            section.tables.append(("Plateau check", plateau))
        path = figures / f"{stem}-welch.png"
        save(
            welch_plot(
                series,
                scenario=scenario,
                dispatchers=dispatchers,
                palette=palette,
                warmup_s=warmup,
                window_s=window,
            ),
            path,
        )
        section.figures.append(
            Figure(
                path,
                "Warm-up check (Welch's method): the across-seed mean throughput per window, "
                "smoothed; the warm-up is long enough if the curves have levelled off by the "
                "dashed line.",
            )
        )
    trained = training_curves_of([Path(d) for d in frame["directory"]])
    if not trained.empty:
        path = figures / f"{stem}-training-curves.png"
        label = "flow time (s)" if frame["score_name"].iloc[0] == "flow_time" else "score /min"
        save(training_curves(trained, scenario=scenario, palette=palette, score_label=label), path)
        section.figures.append(
            Figure(
                path,
                "Training curves of the dispatchers trained outside the run (the deep-RL "
                "baselines): the score of each finished training episode, with sampled "
                "actions on training seeds, against the decisions trained so far. The table "
                "above scores each trained policy frozen.",
            )
        )
    layout, problem = _layout_for(runs, scenario)
    if layout is not None:
        heat = _heat(runs, scenario, layout)
        if heat:
            path = figures / f"{stem}-plant.png"
            save(plant_heat(layout, heat, scenario=scenario), path)
            section.figures.append(
                Figure(
                    path,
                    f"The plant ({layout.name}, {len(layout.node_ids)} locations; one-way "
                    "paths, arrows give the direction) and where each dispatcher's AGVs spent "
                    "their time: share of all AGV time at each location, mean over seeds.",
                )
            )
        animation = _animation(runs, scenario, baseline, layout, figures / f"{stem}-run.gif")
        if animation is not None:
            section.figures.append(animation)
    else:
        section.intro.append(f"Plant figure left out: {problem}")
    return section


def _testbed_section(
    runs: RunSet,
    scenario: str,
    testbed: str,
    section: Section,
    palette: Palette,
    figures: Path,
) -> Section:
    """A scenario of another testbed than the plant: its own declared measures."""
    frame = runs.summaries[runs.summaries["scenario"] == scenario]
    dispatchers = runs.dispatchers(scenario)
    horizons = sorted(set(frame["horizon_s"].dropna()))
    units = {str(r.get("horizon_unit", "")) for r in runs.records if r.get("scenario") == scenario}
    seeds = sorted(set(frame["seed"].astype(int)))
    section.intro.append(
        f"Testbed {testbed}; horizon {', '.join(f'{h:g}' for h in horizons)} "
        f"{', '.join(sorted(units))}; {len(dispatchers)} dispatcher(s), seeds "
        f"{', '.join(map(str, seeds))}."
    )
    header, rows, note = measures_table(runs.records, scenario, dispatchers)
    section.tables.append(("Measures", Table(header, rows, note)))
    extra = stats_table(runs, scenario)
    if extra is not None:
        section.tables.append(("Dispatcher statistics", extra))
    series = runs.timeseries
    if not series.empty:
        series = series[series["scenario"] == scenario].dropna(axis=1, how="all")
    for declared_figures in (measure_figures, declared_curve_figures):
        declared_figures(
            series,
            runs.records,
            scenario=scenario,
            dispatchers=dispatchers,
            palette=palette,
            directory=figures,
            slug=slug(scenario),
            add=lambda path, caption: section.figures.append(Figure(path, caption)),
        )
    _routes(runs, scenario, section, figures)
    return section


def _routes(runs: RunSet, scenario: str, section: Section, figures: Path) -> None:
    """Figures drawn from what the runs' summaries carry (``routes``: agents' paths on a
    floor plan; the trash task's learned policies, the paper's Figure 2)."""
    records = [r for r in runs.records if r.get("scenario") == scenario]
    drawn = routes_figure(records)
    if drawn is not None:
        figure, caption = drawn
        path = figures / f"{slug(scenario)}-routes.png"
        save(figure, path)
        section.figures.append(Figure(path, caption))


REPORT_FRAMES = 30
"""Frames of the report's animation: half a minute of simulated time, one frame a second."""


def _animation(
    runs: RunSet, scenario: str, baseline: str, layout: Layout, path: Path
) -> Figure | None:
    """A short animation of one traced run of ``scenario`` (the baseline's if traced)."""
    from fms.trace import TRACE_FILE
    from reports.animation import AnimationError, animate_trace, load_run_trace

    frame = runs.summaries[runs.summaries["scenario"] == scenario]
    traced = [
        (str(row.dispatcher), int(row.seed), Path(str(row.directory)))
        for row in frame.itertuples()
        if (Path(str(row.directory)) / TRACE_FILE).exists()
    ]
    if not traced:
        return None
    dispatcher, seed, directory = min(traced, key=lambda run: (run[0] != baseline, run[1]))
    try:
        trace = load_run_trace(directory)
        warmup = float(frame["warmup_s"].dropna().min()) if frame["warmup_s"].notna().any() else 0.0
        # Start after the warm-up, where the plant has filled, if the run lasts that long.
        start = warmup if warmup + REPORT_FRAMES <= trace.horizon_s else 0.0
        end = min(start + REPORT_FRAMES, trace.horizon_s)
        animate_trace(trace, layout, path, start_s=start, end_s=end, mp4=False)
    except AnimationError as error:
        warnings.warn(f"{directory}: animation left out: {error}", stacklevel=2)
        return None
    return Figure(
        path,
        f"The run {dispatcher}, seed {seed}, from its trace, {start:g} to {end:g} simulated s, "
        "one frame a second: AGVs (white empty, blue a part i, orange an assembly Ai), buffer "
        "levels [in brackets; Load: parts in the warehouse] and the deliveries so far. "
        "fms-bench animate RUN_DIR makes a longer one.",
    )


def _window(runs: RunSet, scenario: str) -> float | None:
    path = runs.scenario_files.get(scenario)
    if path is None:
        return None
    try:
        return load_scenario(path).metrics.window_s
    except ScenarioError:
        return None


def failures_table(runs: RunSet, root: Path) -> Table | None:
    """The failed runs with their errors; paths by :func:`shown_path` from ``root``."""
    if not runs.errors:
        return None
    rows = [
        [
            str(e.get("scenario")),
            str(e.get("dispatcher")),
            str(e.get("seed")),
            f"{e.get('type', 'Error')}: {e.get('message', '')}",
            shown_path(Path(e["directory"]) / "error.json", root),
        ]
        for e in runs.errors
    ]
    return Table(
        ["scenario", "dispatcher", "seed", "error", "details"],
        rows,
        "These runs raised; the others are reported without them. Rerun the sweep with "
        "--resume to retry them.",
    )


def provenance_tables(runs: RunSet, root: Path) -> list[tuple[str, Table]]:
    """What produced the runs: versions, commits, command lines, executors, wall times;
    paths by :func:`shown_path` from ``root``."""
    prov = runs.provenance

    def distinct(key: str) -> list[str]:
        return list(dict.fromkeys(str(p.get(key)) for p in prov))

    executors = list(
        dict.fromkeys(
            f"{e.get('kind')} x{e.get('workers')}"
            + (f" at {e.get('scheduler')}" if e.get("scheduler") else "")
            for p in prov
            if isinstance(e := p.get("executor"), dict)
        )
    )
    hosts = list(
        dict.fromkeys(str(e.get("host")) for p in prov if isinstance(e := p.get("executor"), dict))
    )
    commands = list(
        dict.fromkeys(
            shlex.join(shown_argument(str(a), root) for a in p["command_line"])
            for p in prov
            if isinstance(p.get("command_line"), list)
        )
    )
    walls = runs.summaries["wall_s"].dropna()
    started = sorted(str(p.get("started_utc")) for p in prov if p.get("started_utc"))
    rows = [
        ["package", ", ".join(f"fms-bench {v}" for v in distinct("version"))],
        ["git commit", ", ".join(distinct("git_commit"))],
        ["Python", ", ".join(distinct("python"))],
        ["platform", ", ".join(distinct("platform"))],
        ["executor", ", ".join(executors) or "—"],
        ["hosts", ", ".join(hosts) or "—"],
        ["runs", f"{len(runs.summaries)} finished, {len(runs.errors)} failed"],
        [
            "wall time of the runs",
            f"{walls.sum():.1f} s in all, {walls.mean():.2f} s per run, longest {walls.max():.2f} s"
            if len(walls)
            else "—",
        ],
        ["started (UTC)", f"{started[0]} .. {started[-1]}" if started else "—"],
    ]
    tables = [("Versions, executor and wall time", Table(["", ""], rows))]
    tables.append(
        (
            "Command lines",
            Table(
                ["command"],
                [[c] for c in commands],
                "Absolute paths are shown relative to this report's folder if inside it, "
                "else by name only.",
            ),
        )
    )
    if runs.duplicates:
        tables.append(
            (
                "Left out",
                Table(
                    ["run directory"],
                    [[shown_path(d, root)] for d in runs.duplicates],
                    "Same scenario, dispatcher and seed as a run found earlier.",
                ),
            )
        )
    return tables


def write_report(dirs: Sequence[Path], *, out: Path, baseline: str | None = None) -> Path:
    """Read the runs under ``dirs`` and write the report into ``out``; see ``build_report``."""
    runs = load_runs(dirs)
    chosen = _pick_baseline(runs, baseline)
    out.mkdir(parents=True, exist_ok=True)
    figures = out / "figures"
    palette = Palette(runs.dispatchers())
    sections = [scenario_section(runs, s, chosen, palette, figures) for s in runs.scenarios]
    sections += protocol_sections(dirs, runs, figures=figures, palette=palette)
    generated = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    where = ", ".join(
        "this folder" if (shown := shown_path(d, out)) == "." else shown for d in dirs
    )
    header = [
        f"{len(runs.summaries)} finished run(s), {len(runs.errors)} failed, from {where}; "
        f"generated {generated} from the run files alone.",
    ]
    if chosen:
        header.append(f"Baseline for the paired differences: {chosen}.")
    report = Report(
        title="fms-bench report",
        header=header,
        failures=failures_table(runs, out),
        sections=sections,
        provenance=provenance_tables(runs, out),
        scenario_toml={name: shown_toml(text, out) for name, text in runs.scenario_toml.items()},
    )
    write_atomic(out / "report.md", to_markdown(report, out))
    path = out / "report.html"
    write_atomic(path, to_html(report))
    return path
