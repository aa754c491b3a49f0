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

from reports.build import Figure, Section, Table, _ci, _slug
from reports.figures import Palette, learning_curves, save
from reports.runs import RunSet
from reports.stats import CONFIDENCE, paired_difference, t_interval

PROTOCOL_FILE = "protocol.json"
"""Written by ``fms-bench evaluate`` (``fms_bench.protocol.PROTOCOL_FILE``)."""

ONLINE_SHARE = 0.1
"""The online result is the mean throughput of this last share of the training windows."""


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
    """Mean throughput per minute over the last ``share`` of a run's windows (at least one)."""
    values = timeseries["throughput_per_min"].astype(float).tolist()
    if not values:
        return math.nan
    k = max(1, math.ceil(share * len(values)))
    return math.fsum(values[-k:]) / k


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


def _held_out(runs: RunSet, scenario: str, dispatcher: str, seeds: set[int]) -> dict[int, float]:
    frame = runs.summaries
    frame = frame[(frame["scenario"] == scenario) & (frame["dispatcher"] == dispatcher)]
    return {
        int(seed): float(value)
        for seed, value in zip(frame["seed"], frame["throughput_per_min"], strict=True)
        if int(seed) in seeds
    }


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
            for learner, pairs in learners.items():
                trained_seeds = sorted(set(pairs.values()))
                series = _training_series(training, scenario, learner, trained_seeds)
                curves += series.values()
                online = {seed: online_throughput(frame) for seed, frame in series.items()}
                frozen[learner] = _held_out(runs, scenario, learner, held)
                rows.append(
                    [
                        learner,
                        "online (last 10 % of training)",
                        _seeds(list(online)),
                        _ci(t_interval(list(online.values()))),
                    ]
                )
                rows.append(
                    [
                        learner,
                        "frozen, held-out",
                        _seeds(list(frozen[learner])),
                        _ci(t_interval(list(frozen[learner].values()))),
                    ]
                )
            rule_values = {rule: _held_out(runs, scenario, rule, held) for rule in rules}
            for rule, values in rule_values.items():
                rows.append(
                    [
                        rule,
                        "rule, held-out",
                        _seeds(list(values)),
                        _ci(t_interval(list(values.values()))),
                    ]
                )
            section.tables.append(
                (
                    "Online and frozen throughput",
                    Table(
                        ["dispatcher", "result", "seeds", f"throughput /min, mean [{level} CI]"],
                        rows,
                        f"Two-sided {level} Student-t intervals over the seeds listed. Online: "
                        "per training seed, the mean of the last 10 % of its time-series "
                        "windows, while still exploring and learning. Frozen: the saved policy "
                        "acting without learning on seeds it never saw.",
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
                        row.append(f"{_ci(diff, signed=True)}{flag} ({diff.n} pairs)")
                    diffs.append(row)
                section.tables.append(
                    (
                        "Frozen learner against the rules, paired by held-out seed",
                        Table(
                            header,
                            diffs,
                            "Mean of (frozen learner − rule) over the held-out seeds both ran "
                            "(common random numbers: the same arrivals, part types and "
                            "assembly times); * marks an interval that excludes 0.",
                        ),
                    )
                )
            if curves:
                path = figures / f"{_slug(scenario)}-online-learning-curves.png"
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
                        "Online: the training runs' learning curves (throughput per window, "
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
