"""Reading run directories: the only input a report has.

A run directory is any folder holding ``summary.json`` (a finished run) or ``error.json``
(a failed one), with ``timeseries.csv``, ``scenario.toml`` and ``provenance.json`` beside
it. Folders are searched recursively, so a report can combine several sweeps; an evaluation
directory nested inside (one holding ``protocol.json``) is left out of its parent's report.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from reports import ReportError

SUMMARY_COLUMNS = (
    "scenario",
    "dispatcher",
    "seed",
    "horizon_s",
    "warmup_s",
    "throughput_per_min",
    "bound_per_min",
    "share_of_bound",
    "assemblies_delivered",
    "flow_time_mean_s",
    "wip_mean",
    "agv_utilisation",
    "wall_s",
    "bound_full_fleet_per_min",
    "score_name",
    "score",
    "credited_share_of_bound",
    "throughput_mix_per_min",
    "served_share_min",
    "score_bound",
)
"""The summary fields the report's tables use, one column each."""

TEXT_COLUMNS = frozenset({"score_name"})
"""The summary columns that are text, not numbers."""


@dataclass
class RunSet:
    """Every run found under some folders.

    Attributes:
        summaries: one row per finished run, ``SUMMARY_COLUMNS`` plus ``directory``.
        records: the full ``summary.json`` of each finished run, in the same order.
        timeseries: every ``timeseries.csv`` row, with scenario, dispatcher and seed columns.
        scenario_toml: scenario name -> its resolved TOML (from the first run of it).
        scenario_files: scenario name -> the path of that TOML.
        provenance: every ``provenance.json``, with the run's directory under "directory".
        errors: every ``error.json``, with "directory".
        duplicates: run directories left out because an earlier one had the same scenario,
            dispatcher and seed.
    """

    summaries: pd.DataFrame
    records: list[dict[str, Any]]
    timeseries: pd.DataFrame
    scenario_toml: dict[str, str] = field(default_factory=dict)
    scenario_files: dict[str, Path] = field(default_factory=dict)
    provenance: list[dict[str, Any]] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)
    duplicates: list[Path] = field(default_factory=list)

    @property
    def scenarios(self) -> list[str]:
        """Scenario names, in the order first found."""
        names = list(self.summaries["scenario"]) + [str(e.get("scenario")) for e in self.errors]
        return list(dict.fromkeys(names))

    def dispatchers(self, scenario: str | None = None) -> list[str]:
        """Dispatcher ids with finished runs (of ``scenario``), in the order first found."""
        frame = self.summaries
        if scenario is not None:
            frame = frame[frame["scenario"] == scenario]
        return list(dict.fromkeys(frame["dispatcher"]))


def _json(path: Path, unreadable: list[str] | None = None) -> dict[str, Any] | None:
    """The JSON object in ``path``; None if it cannot be read, said in a warning, or added
    to ``unreadable`` for the caller to say."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        problem = f"{path}: unreadable, left out of the report: {error}"
        if unreadable is None:
            warnings.warn(problem, stacklevel=3)
        else:
            unreadable.append(problem)
        return None
    return data if isinstance(data, dict) else None


def _json_if(path: Path) -> dict[str, Any] | None:
    return _json(path) if path.exists() else None


def _run_dirs(roots: Sequence[Path]) -> list[Path]:
    found: dict[Path, None] = {}
    for root in roots:
        if not root.is_dir():
            raise ReportError(f"{root}: no such directory")
        # An evaluation nested in a training sweep (fms-bench evaluate's default DIR/eval,
        # marked by its protocol.json) has its own report: held-out runs are not training runs.
        nested = [p.parent for p in root.rglob("protocol.json") if p.parent != root]
        for name in ("summary.json", "error.json"):
            for path in root.rglob(name):
                if not any(path.is_relative_to(folder) for folder in nested):
                    found[path.parent] = None
    return sorted(found, key=_natural)


def _natural(path: Path) -> tuple[tuple[int, str, int], ...]:
    """Sort key: by path component, numbers as numbers (``seed-2`` before ``seed-10``)."""
    key = []
    for part in path.parts:
        match = re.fullmatch(r"(.*?)(\d+)", part)
        key.append((0, match[1], int(match[2])) if match else (0, part, -1))
    return tuple(key)


def load_runs(roots: Sequence[Path]) -> RunSet:
    """Read every run directory under ``roots``.

    Raises:
        ReportError: a root is not a directory, or no run is found under any.
    """
    summaries: list[dict[str, Any]] = []
    records: list[dict[str, Any]] = []
    series: list[pd.DataFrame] = []
    runs = RunSet(summaries=pd.DataFrame(), records=[], timeseries=pd.DataFrame())
    seen: set[tuple[str, str, int]] = set()
    directories = _run_dirs(roots)
    unreadable: list[str] = []  # said once the report is known to go on (else in the error)
    for directory in directories:
        summary = (
            _json(directory / "summary.json", unreadable)
            if (directory / "summary.json").exists()
            else None
        )
        error = None
        if summary is None and (directory / "error.json").exists():
            error = _json(directory / "error.json", unreadable)
        record = summary if summary is not None else error
        if record is None:
            continue
        try:
            key = (str(record["scenario"]), str(record["dispatcher"]), int(record["seed"]))
        except (KeyError, TypeError, ValueError):
            warnings.warn(
                f"{directory}: run file without scenario, dispatcher and seed, left out",
                stacklevel=2,
            )
            continue
        if key in seen:
            runs.duplicates.append(directory)
            continue
        seen.add(key)
        scenario = key[0]
        toml = directory / "scenario.toml"
        if scenario not in runs.scenario_toml and toml.exists():
            runs.scenario_toml[scenario] = toml.read_text(encoding="utf-8")
            runs.scenario_files[scenario] = toml
        prov = (
            _json(directory / "provenance.json")
            if (directory / "provenance.json").exists()
            else None
        )
        if prov is not None:
            runs.provenance.append({**prov, "directory": str(directory)})
        if error is not None:
            runs.errors.append({**error, "directory": str(directory)})
            continue
        assert summary is not None
        summaries.append(
            {column: summary.get(column) for column in SUMMARY_COLUMNS}
            | {"directory": str(directory)}
        )
        records.append(summary)
        csv = directory / "timeseries.csv"
        if csv.exists():
            frame = pd.read_csv(csv)
            frame.insert(0, "seed", key[2])
            frame.insert(0, "dispatcher", key[1])
            frame.insert(0, "scenario", scenario)
            series.append(frame)
    if not summaries and not runs.errors:
        where = ", ".join(str(root) for root in roots)
        if unreadable:
            raise ReportError(
                f"no readable run files under {where}: {len(unreadable)} of "
                f"{len(directories)} run file(s) cannot be read ({unreadable[0]})"
            )
        raise ReportError(f"no run files (summary.json or error.json) under {where}")
    for problem in unreadable:
        warnings.warn(problem, stacklevel=2)
    columns = [*SUMMARY_COLUMNS, "directory"]
    runs.summaries = pd.DataFrame(summaries, columns=columns)
    for column in SUMMARY_COLUMNS[3:]:
        if column in TEXT_COLUMNS:
            continue
        runs.summaries[column] = pd.to_numeric(runs.summaries[column], errors="coerce")
    runs.records = records
    runs.timeseries = pd.concat(series, ignore_index=True) if series else pd.DataFrame()
    return runs
