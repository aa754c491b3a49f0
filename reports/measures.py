"""A report section for a testbed other than the plant, read from the names its runs carry.

A run's ``summary.json`` names its testbed (``testbed``), the measure tables lead with
(``headline``) and the measures worth tabulating (``measures``); its ``timeseries.csv``
starts with the clock column. A summary may also declare ``learning_curves``: tables
``{x = column, y = column, log = bool}`` of its time series to draw, smoothed, against another
column than the clock (the trash task's steps per episode against the episode). Nothing here
knows what a taxi is (``docs/testbeds.md``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure as PlotFigure

from fms.loader import RENAMED_TESTBEDS
from reports.figures import Palette, save, style
from reports.stats import CONFIDENCE, t_interval


def testbed_of(records: Sequence[Mapping[str, Any]], scenario: str) -> str:
    """The testbed the runs of ``scenario`` ran on (the plant, ``"plant"``, by default; a run
    recorded under the plant's old name counts as the plant's)."""
    for record in records:
        if record.get("scenario") == scenario:
            name = str(record.get("testbed") or "plant")
            return RENAMED_TESTBEDS.get(name, name)
    return "plant"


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


def declared_curves(records: Sequence[Mapping[str, Any]], scenario: str) -> list[dict[str, Any]]:
    """The ``learning_curves`` the runs of ``scenario`` declare, each once, in order."""
    found: list[dict[str, Any]] = []
    for record in records:
        if record.get("scenario") != scenario:
            continue
        for curve in record.get("learning_curves") or []:
            if (
                isinstance(curve, Mapping)
                and isinstance(curve.get("x"), str)
                and isinstance(curve.get("y"), str)
                and dict(curve) not in found
            ):
                found.append(dict(curve))
    return found


def smoothing_points(n: int) -> int:
    """Points in each rolling mean of a declared curve: about a fiftieth of it, at least 1."""
    return max(1, n // 50)


def declared_curve(
    series: pd.DataFrame,
    *,
    x: str,
    y: str,
    log: bool,
    dispatchers: Sequence[str],
    palette: Palette,
    scenario: str,
) -> tuple[PlotFigure, int]:
    """``y`` against ``x`` per dispatcher: each seed's rolling mean (centred), then the mean
    over seeds with its t band, over the ``x`` values every seed reached. Returns the figure
    and the widest rolling window used."""
    widest = 1
    with style():
        figure, ax = plt.subplots(figsize=(7.0, 3.6))
        for d in dispatchers:
            frame = series[series["dispatcher"] == d]
            if frame.empty or x not in frame or y not in frame:
                continue
            smoothed = []
            for _, seed_frame in frame.groupby("seed"):
                ordered = seed_frame.sort_values(x)
                window = smoothing_points(len(ordered))
                widest = max(widest, window)
                values = ordered[y].rolling(window, center=True, min_periods=1).mean()
                smoothed.append(pd.Series(values.to_numpy(), index=ordered[x].to_numpy()))
            wide = pd.concat(smoothed, axis=1).dropna()
            if wide.empty:
                continue
            mean = wide.mean(axis=1)
            ax.plot(mean.index, mean.values, label=d, **palette(d))
            bands = [t_interval(row.tolist()) for _, row in wide.iterrows()]
            low = [b.low for b in bands]
            high = [b.high for b in bands]
            if not all(math.isnan(v) for v in low):
                ax.fill_between(mean.index, low, high, alpha=0.15, color=palette(d)["color"])
        if log:
            ax.set_yscale("log")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(f"{scenario}: {y} per {x}")
        ax.legend(loc="best")
    return figure, widest


def declared_curve_figures(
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
    """Save each declared learning curve the time series holds; ``add`` each."""
    for curve in declared_curves(records, scenario):
        x, y = curve["x"], curve["y"]
        if series.empty or x not in series.columns or y not in series.columns:
            continue
        figure, widest = declared_curve(
            series,
            x=x,
            y=y,
            log=bool(curve.get("log")),
            dispatchers=dispatchers,
            palette=palette,
            scenario=scenario,
        )
        path = directory / f"{slug}-{y}-per-{x}.png"
        save(figure, path)
        scale = ", log scale" if curve.get("log") else ""
        add(
            path,
            f"{y} against {x}{scale}: each seed's rolling mean over up to {widest} "
            f"consecutive {x}s (a fiftieth of the run), then the mean over seeds with its "
            f"{CONFIDENCE:.0%} t-interval band, where every seed has the {x}.",
        )
