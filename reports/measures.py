"""A report section for a testbed other than the plant, read from the names its runs carry.

A run's ``summary.json`` names its testbed (``testbed``), the measure tables lead with
(``headline``) and the measures worth tabulating (``measures``); its ``timeseries.csv``
starts with the clock column. Nothing here knows what a taxi is (``docs/testbeds.md``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure as PlotFigure

from reports.figures import Palette, save, style
from reports.stats import CONFIDENCE, t_interval


def testbed_of(records: Sequence[Mapping[str, Any]], scenario: str) -> str:
    """The testbed the runs of ``scenario`` ran on (the plant, ``"fms"``, by default)."""
    for record in records:
        if record.get("scenario") == scenario:
            return str(record.get("testbed") or "fms")
    return "fms"


def measures_of(records: Sequence[Mapping[str, Any]], scenario: str) -> list[str]:
    """The measure names the runs of ``scenario`` declare, headline first."""
    names: list[str] = []
    for record in records:
        if record.get("scenario") != scenario:
            continue
        for name in [record.get("headline"), *(record.get("measures") or [])]:
            if isinstance(name, str) and name not in names:
                names.append(name)
    return names


def measures_table(
    records: Sequence[Mapping[str, Any]], scenario: str, dispatchers: Sequence[str]
) -> tuple[list[str], list[list[str]], str]:
    """Per dispatcher, each declared measure: mean over seeds with its t-interval."""
    names = measures_of(records, scenario)
    level = f"{CONFIDENCE:.0%}"
    header = ["dispatcher", "seeds", *(f"{name}, mean [{level} CI]" for name in names)]
    rows = []
    for d in dispatchers:
        mine = [r for r in records if r.get("scenario") == scenario and r.get("dispatcher") == d]
        cells = [d, str(len(mine))]
        for name in names:
            values = [float(r[name]) for r in mine if isinstance(r.get(name), int | float)]
            iv = t_interval(values)
            if not values:
                cells.append("—")
            elif math.isnan(iv.low):
                cells.append(f"{iv.mean:.3f}")
            else:
                cells.append(f"{iv.mean:.3f} [{iv.low:.3f}, {iv.high:.3f}]")
        rows.append(cells)
    note = (
        f"Two-sided {level} Student-t intervals over seeds. The measures and their meaning "
        "are the testbed's (docs/testbeds.md)."
    )
    return header, rows, note


def measure_curves(
    series: pd.DataFrame,
    *,
    clock: str,
    measure: str,
    dispatchers: Sequence[str],
    palette: Palette,
    scenario: str,
) -> PlotFigure:
    """``measure`` against ``clock`` per dispatcher: mean over seeds with its t band."""
    with style():
        figure, ax = plt.subplots(figsize=(7.0, 3.6))
        for d in dispatchers:
            frame = series[series["dispatcher"] == d]
            if frame.empty or measure not in frame:
                continue
            grouped = frame.groupby(clock)[measure]
            mean = grouped.mean()
            ax.plot(mean.index, mean.values, label=d, **palette(d))
            bands = [t_interval(group.dropna().tolist()) for _, group in grouped]
            low = [b.low for b in bands]
            high = [b.high for b in bands]
            if not all(math.isnan(x) for x in low):
                ax.fill_between(mean.index, low, high, alpha=0.15, color=palette(d)["color"])
        ax.set_xlabel(clock)
        ax.set_ylabel(measure)
        ax.set_title(f"{scenario}: {measure}")
        ax.legend(loc="best")
    return figure


def measure_figures(
    series: pd.DataFrame,
    records: Sequence[Mapping[str, Any]],
    *,
    scenario: str,
    dispatchers: Sequence[str],
    palette: Palette,
    directory: Path,
    slug: str,
    add: Callable[[Path, str], None],
) -> None:
    """Save one curve per declared measure that the time series holds; ``add`` each."""
    if series.empty:
        return
    columns = [c for c in series.columns if c not in ("scenario", "dispatcher", "seed")]
    if not columns:
        return
    clock = columns[0]
    for measure in measures_of(records, scenario):
        if measure not in series.columns:
            continue
        path = directory / f"{slug}-{measure}.png"
        save(
            measure_curves(
                series,
                clock=clock,
                measure=measure,
                dispatchers=dispatchers,
                palette=palette,
                scenario=scenario,
            ),
            path,
        )
        add(
            path,
            f"{measure} per time-series window against {clock}: mean over seeds with its "
            f"{CONFIDENCE:.0%} t-interval band.",
        )
