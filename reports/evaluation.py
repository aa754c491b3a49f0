"""The report's section on the train/evaluate protocol: online against frozen, held-out.

``fms-bench evaluate`` writes ``protocol.json`` into its output directory: where the training
sweep is (relative to it), the training and held-out seeds, and which training seed's policy
evaluated which held-out seed. From it and the run files this section compares, per scenario
and learner, the online result (the last 10 % of the training run's time-series windows, mean
over training seeds) with the frozen policy on the held-out seeds, and the frozen policy with
each rule on the same held-out seeds, paired by seed (common random numbers).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from reports.document import Figure, Section, Table, format_interval, slug
from reports.figures import Palette, learning_curves, save
from reports.mix import SCORE_HEADERS, UNSERVED_NOTE, mix_cell, unserved_mark
from reports.runs import RunSet
from reports.stats import CONFIDENCE, paired_difference, t_interval

PROTOCOL_FILE = "protocol.json"
"""Written by ``fms-bench evaluate`` (``fms_bench.protocol.PROTOCOL_FILE``)."""

ONLINE_SHARE = 0.1
"""The online result is the score over this last share of the training windows."""


def read_protocol(directory: Path) -> dict[str, Any] | None:
    """The ``protocol.json`` of an evaluation directory, or None."""
    path = directory / PROTOCOL_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def online_throughput(timeseries: pd.DataFrame, share: float = ONLINE_SHARE) -> float:
    """Mean throughput per minute over the last ``share`` of a run's windows (at least one);
    NaN for a time series without it (another testbed's, which counts in steps)."""
    if "throughput_per_min" not in timeseries:
        return math.nan
    values = timeseries["throughput_per_min"].astype(float).tolist()
    if not values:
        return math.nan
    k = max(1, math.ceil(share * len(values)))
    return math.fsum(values[-k:]) / k


def online_mix(timeseries: pd.DataFrame, share: float = ONLINE_SHARE) -> float:
    """The demanded mix delivered per minute over the last ``share`` of a run's windows (at
    least one): the span's arrivals times its worst-served type's share of its own arrivals
    delivered (docs/model.md section 7.2, without the credited rule, which needs the
    machines' starts). NaN for a time series without per-type counts."""
    arrived = sorted(c for c in timeseries.columns if c.startswith("arrived_t"))
    if not arrived or len(timeseries) == 0:
        return math.nan
    k = max(1, math.ceil(share * len(timeseries)))
    end = timeseries.iloc[-1]
    start = timeseries.iloc[-k - 1] if k < len(timeseries) else None
    span = float(end["t_s"]) - (float(start["t_s"]) if start is not None else 0.0)
    offered = []
    served = []
    for column in arrived:
        delivered = "delivered_" + column.removeprefix("arrived_")
        a = float(end[column]) - (float(start[column]) if start is not None else 0.0)
        d = float(end[delivered]) - (float(start[delivered]) if start is not None else 0.0)
        offered.append(a)
        if a > 0:
            served.append(min(d / a, 1.0))
    if span <= 0 or not served:
        return math.nan
    return sum(offered) * min(served) * 60.0 / span


def online_score(timeseries: pd.DataFrame, score_name: str) -> float:
    """The online result in the scenario's score: the mix for throughput (raw throughput
    for a run recorded before per-type counts), and the raw throughput otherwise (a flow
    time needs the whole window; the frozen runs carry it)."""
    if score_name == "throughput":
        mix = online_mix(timeseries)
        return online_throughput(timeseries) if math.isnan(mix) else mix
    return online_throughput(timeseries)


def _training_series(
    training: Path, scenario: str, learner: str, seeds: Sequence[int]
) -> dict[int, pd.DataFrame]:
    found = {}
    for seed in seeds:
        csv = training / scenario / learner / f"seed-{seed}" / "timeseries.csv"
        if csv.is_file():
            frame = pd.read_csv(csv)
            frame.insert(0, "seed", seed)
            frame.insert(0, "dispatcher", learner)
            frame.insert(0, "scenario", scenario)
            found[seed] = frame
    return found


def _held_out(
    runs: RunSet, scenario: str, dispatcher: str, seeds: set[int], column: str = "score"
) -> dict[int, float]:
    frame = runs.summaries
    frame = frame[(frame["scenario"] == scenario) & (frame["dispatcher"] == dispatcher)]
    return {
        int(seed): float(value)
        for seed, value in zip(frame["seed"], frame[column], strict=True)
        if int(seed) in seeds
    }


def _records(runs: RunSet, scenario: str, dispatcher: str, seeds: set[int]) -> list[Any]:
    return [
        r
        for r in runs.records
        if r.get("scenario") == scenario
        and r.get("dispatcher") == dispatcher
        and int(r.get("seed", -1)) in seeds
    ]


def _held_row(
    runs: RunSet,
    scenario: str,
    held: set[int],
    digits: int,
    dispatcher: str,
    result: str,
    values: dict[int, float],
) -> list[str]:
    """A held-out row of the protocol table: the score, the served mix, raw throughput."""
    raw = _held_out(runs, scenario, dispatcher, held, "throughput_per_min")
    records = _records(runs, scenario, dispatcher, held)
    return [
        dispatcher + unserved_mark(records),
        result,
        _seeds(list(values)),
        format_interval(t_interval(list(values.values())), digits),
        mix_cell(records),
        format_interval(t_interval(list(raw.values()))),
    ]


def _seeds(seeds: Sequence[int]) -> str:
    return ", ".join(map(str, sorted(seeds))) or "—"


def protocol_sections(
    dirs: Sequence[Path], runs: RunSet, *, figures: Path, palette: Palette
) -> list[Section]:
    """One section per scenario evaluated by ``fms-bench evaluate`` under ``dirs``: tables,
    and the training runs' learning curves (written into ``figures``)."""
    sections = []
    level = f"{CONFIDENCE:.0%}"
    for directory in dirs:
        record = read_protocol(directory)
        if record is None:
            continue
        training = (directory / str(record.get("training_dir", ""))).resolve()
        held = {int(seed) for seed in record.get("held_out_seeds", [])}
        rules = [str(rule) for rule in record.get("rules", [])]
        by_scenario: dict[str, dict[str, dict[str, int]]] = {}
        for key, pairs in dict(record.get("pairing", {})).items():
            scenario, _, learner = str(key).partition("/")
            by_scenario.setdefault(scenario, {})[learner] = {k: int(v) for k, v in pairs.items()}
        for scenario, learners in by_scenario.items():
            section = Section(title=f"Online against frozen, held-out: {scenario}")
            section.intro.append(
                f"Training runs in {training.name}/ (seeds "
                f"{_seeds(record.get('training_seeds', []))}), frozen policies and rules on "
                f"held-out seeds {_seeds(sorted(held))}, {record.get('horizon_s', 0):g} "
                "simulated s each. Held-out seed j is run by the policy of training seed j "
                "(pairing below); the frozen interval is over those runs, so it counts the "
                "variance of training and of evaluation."
            )
            transfers = sorted(
                {
                    str(r.get("dispatcher"))
                    for r in runs.records
                    if r.get("scenario") == scenario and r.get("transfer")
                }
            )
            if transfers:
                section.intro.append(
                    f"Transfer study: {', '.join(transfers)} evaluated with policies trained "
                    "on another scenario (--allow-other-scenario)."
                )
            frozen: dict[str, dict[int, float]] = {}
            curves: list[pd.DataFrame] = []
            rows = []
            names = runs.summaries.loc[
                runs.summaries["scenario"] == scenario, "score_name"
            ].dropna()
            score_name = str(names.iloc[0]) if len(names) else "throughput"
            # Runs written before summaries carried a score compare raw throughput, as then.
            column = "score" if len(names) else "throughput_per_min"
            digits = 1 if score_name == "flow_time" else 3

            for learner, pairs in learners.items():
                trained_seeds = sorted(set(pairs.values()))
                series = _training_series(training, scenario, learner, trained_seeds)
                curves += series.values()
                online = {seed: online_score(frame, score_name) for seed, frame in series.items()}
                raw_online = {seed: online_throughput(frame) for seed, frame in series.items()}
                frozen[learner] = _held_out(runs, scenario, learner, held, column)
                online_value = (
                    format_interval(t_interval(list(online.values())), digits)
                    if score_name == "throughput"
                    else "—"
                )
                rows.append(
                    [
                        learner,
                        "online (last 10 % of training)",
                        _seeds(list(online)),
                        online_value,
                        "—",
                        format_interval(t_interval(list(raw_online.values()))),
                    ]
                )
                rows.append(
                    _held_row(
                        runs, scenario, held, digits, learner, "frozen, held-out", frozen[learner]
                    )
                )
            rule_values = {rule: _held_out(runs, scenario, rule, held, column) for rule in rules}
            for rule, values in rule_values.items():
                rows.append(_held_row(runs, scenario, held, digits, rule, "rule, held-out", values))
            score_header = SCORE_HEADERS.get(score_name, "score")
            section.tables.append(
                (
                    "Online and frozen: the score and the served mix",
                    Table(
                        [
                            "dispatcher",
                            "result",
                            "seeds",
                            f"{score_header}, mean [{level} CI]",
                            "served mix",
                            f"throughput /min (all types), mean [{level} CI]",
                        ],
                        rows,
                        f"Two-sided {level} Student-t intervals over the seeds listed. Online: "
                        "per training seed, the last 10 % of its time-series windows, while "
                        "still exploring and learning (the mix over that span, without the "
                        "credited rule; a flow time is shown for frozen runs only). Frozen: "
                        "the saved policy acting without learning on seeds it never saw. The "
                        "score is the scenario's (docs/model.md §7.2); the throughput of all "
                        "types counts every delivery, whatever the mix. " + UNSERVED_NOTE,
                    ),
                )
            )
            if rules:
                header = ["frozen learner"] + [f"Δ vs {rule} [{level} CI]" for rule in rules]
                diffs = []
                for learner, values in frozen.items():
                    row = [learner]
                    for rule in rules:
                        diff = paired_difference(values, rule_values[rule])
                        flag = " *" if diff.excludes(0.0) else ""
                        row.append(
                            f"{format_interval(diff, digits, signed=True)}{flag} ({diff.n} pairs)"
                        )
                    diffs.append(row)
                section.tables.append(
                    (
                        "Frozen learner against the rules, paired by held-out seed",
                        Table(
                            header,
                            diffs,
                            "Mean score of (frozen learner − rule) over the held-out seeds "
                            "both ran (common random numbers: the same arrivals, part types and "
                            "assembly times); * marks an interval that excludes 0.",
                        ),
                    )
                )
            # The plant's curves (throughput per minute over seconds); another testbed's
            # training curves are in its training report, in its own measures.
            plant_curves = all({"t_s", "throughput_per_min"} <= set(c.columns) for c in curves)
            if curves and plant_curves:
                path = figures / f"{slug(scenario)}-online-learning-curves.png"
                bounds = runs.summaries.loc[
                    runs.summaries["scenario"] == scenario, "bound_full_fleet_per_min"
                ].dropna()
                save(
                    learning_curves(
                        pd.concat(curves, ignore_index=True),
                        scenario=scenario,
                        dispatchers=list(learners),
                        palette=palette,
                        ceiling=float(bounds.iloc[0]) if len(bounds) else None,
                        warmup_s=None,
                    ),
                    path,
                )
                section.figures.append(
                    Figure(
                        path,
                        "Online: the training runs' learning curves (throughput of all types "
                        "per window, "
                        f"mean over training seeds with its {level} t-interval band); the "
                        "frozen, held-out results are in the first table.",
                    )
                )
            pairing_rows = [
                [learner, ", ".join(f"{h} ← {t}" for h, t in sorted(pairs.items()))]
                for learner, pairs in learners.items()
            ]
            section.tables.append(
                (
                    "Which policy ran which held-out seed",
                    Table(["learner", "held-out seed ← training seed"], pairing_rows),
                )
            )
            sections.append(section)
    return sections
