"""The report's figures: learning curves, the Welch plot, and the plant with its heat map.

One style throughout (``STYLE``), the Agg backend, labels with units, and a colour plus a
line style per dispatcher, the same in every figure, so the figures read in grey-scale print.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from scipy import stats

from fms.drawing import draw_plant, heat_colorbar
from fms.layout import Layout
from reports.stats import CONFIDENCE

STYLE: dict[str, Any] = {
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.6,
    "savefig.bbox": "tight",
}
"""matplotlib settings of every report figure."""

_COLOURS = [plt.get_cmap("tab10")(k) for k in range(10)]
_DASHES = ["-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 1))]
_MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]


def style() -> AbstractContextManager[None]:
    """A context in which matplotlib draws in the report's style."""
    return plt.rc_context(STYLE)  # type: ignore[arg-type]


class Palette:
    """A fixed colour, line style and marker per dispatcher, shared by every figure.

    Args:
        dispatchers: every dispatcher of the report, in table order.
    """

    def __init__(self, dispatchers: Sequence[str]) -> None:
        self._index = {name: k for k, name in enumerate(dict.fromkeys(dispatchers))}

    def __call__(self, dispatcher: str) -> dict[str, Any]:
        """Keyword arguments for ``plot`` that draw ``dispatcher``'s line."""
        k = self._index.setdefault(dispatcher, len(self._index))
        return {
            "color": _COLOURS[k % len(_COLOURS)],
            "linestyle": _DASHES[k % len(_DASHES)],
            "marker": _MARKERS[k % len(_MARKERS)],
            "markersize": 3.5,
            "markevery": 0.1,
        }


def _t_band(frame: pd.DataFrame) -> pd.DataFrame:
    """Per time point: the mean over seeds and its t-interval (columns mean, low, high, n)."""
    grouped = frame.groupby("t_s")["throughput_per_min"]
    out = grouped.agg(["mean", "std", "count"]).rename(columns={"count": "n"})
    q = out["n"].map(lambda n: stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1) if n > 1 else math.nan)
    half = q * out["std"] / np.sqrt(out["n"])
    out["low"] = out["mean"] - half
    out["high"] = out["mean"] + half
    return out


def smoothing_windows(n_windows: int) -> int:
    """How many time-series windows the smoothed learning curve averages over.

    About a twentieth of the run (so a learner's rise keeps its shape), at least three
    windows, at most a quarter of them; 1 (no smoothing) for runs of fewer than eight.
    """
    return max(1, min(n_windows // 4, max(3, round(n_windows / 20))))


def rolling_mean(series: pd.DataFrame, windows: int) -> pd.DataFrame:
    """Each run's throughput replaced by its mean over ``windows`` consecutive windows
    centred on each one; points without a full span at either end are left out.

    Args:
        series: time-series rows with ``scenario``, ``dispatcher``, ``seed``, ``t_s`` and
            ``throughput_per_min``.
        windows: the span, in windows (1 returns the rows unchanged).
    """
    if windows <= 1 or series.empty:
        return series
    keys = ["scenario", "dispatcher", "seed"]
    ordered = series.sort_values([*keys, "t_s"], kind="stable")
    smooth = ordered.groupby(keys, sort=False)["throughput_per_min"].transform(
        lambda s: s.rolling(windows, center=True, min_periods=windows).mean()
    )
    return ordered.assign(throughput_per_min=smooth).dropna(subset=["throughput_per_min"])


def learning_curves(
    series: pd.DataFrame,
    *,
    scenario: str,
    dispatchers: Sequence[str],
    palette: Palette,
    ceiling: float | None,
    warmup_s: float | None,
    smooth: int = 1,
    window_s: float | None = None,
) -> Figure:
    """Throughput per minute against simulated time: the mean over seeds per dispatcher, with
    its 95% t-interval as a band (the paper's Figures 6-10). A rule's line is flat but for
    noise; a learner's rises as it learns.

    Args:
        series: the time-series rows (see :func:`rolling_mean`).
        scenario: for the title.
        dispatchers: the lines to draw, in legend order.
        palette: each dispatcher's colour and line style.
        ceiling: the throughput ceiling, drawn dashed (None or NaN: not drawn).
        warmup_s: the warm-up, drawn dotted.
        smooth: each seed's curve is first a rolling mean over this many windows
            (:func:`rolling_mean`); 1 draws the raw windows.
        window_s: the width of one window, for the title.
    """
    if smooth > 1:
        series = rolling_mean(series, smooth)
    with style():
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        for dispatcher in dispatchers:
            frame = series[series["dispatcher"] == dispatcher]
            if frame.empty:
                continue
            band = _t_band(frame)
            n = int(band["n"].max())
            kwargs = palette(dispatcher)
            ax.plot(band.index, band["mean"], label=f"{dispatcher} (n={n})", **kwargs)
            if n > 1:
                ax.fill_between(
                    band.index,
                    band["low"],
                    band["high"],
                    color=kwargs["color"],
                    alpha=0.15,
                    linewidth=0,
                )
        if ceiling is not None and math.isfinite(ceiling):
            ax.axhline(ceiling, color="#333333", linewidth=1, linestyle=(0, (4, 2)))
            ax.annotate(
                f"ceiling {ceiling:.2f}/min",
                xy=(0.99, ceiling),
                xycoords=("axes fraction", "data"),
                ha="right",
                va="bottom",
                fontsize=8,
                color="#333333",
            )
        if warmup_s:
            ax.axvline(warmup_s, color="#777777", linewidth=0.8, linestyle=":")
        ax.set_xlabel("simulated time (s)")
        ax.set_ylabel("throughput (assemblies per minute)")
        span = f" of {window_s:g} s" if window_s else ""
        if smooth > 1:
            what = f"rolling mean over {smooth} windows{span}"
        else:
            what = f"throughput per window{span}"
        ax.set_title(f"{scenario}: {what}, mean over seeds with {CONFIDENCE:.0%} interval")
        ax.set_ylim(bottom=0)
        ax.legend(loc="lower right", ncols=2 if len(dispatchers) > 4 else 1, framealpha=0.9)
    return fig


def welch_average(values: Sequence[float], w: int) -> list[float]:
    """Welch's moving average of a series, window ``w`` on each side.

    Point i (1-based) averages points i-s .. i+s with s = min(i - 1, w), so the first points
    use shrinking windows; the last ``w`` points have no full window and are left out.
    """
    m = len(values)
    out = []
    for i in range(m - w):
        s = min(i, w)
        out.append(float(np.mean(values[i - s : i + s + 1])))
    return out


def welch_plot(
    series: pd.DataFrame,
    *,
    scenario: str,
    dispatchers: Sequence[str],
    palette: Palette,
    warmup_s: float | None,
    window_s: float | None,
) -> Figure:
    """Welch's plot: the across-seed mean throughput per window, smoothed by Welch's moving
    average, per dispatcher, with the configured warm-up marked. The warm-up is long enough
    if the curves have levelled off by then."""
    with style():
        fig, ax = plt.subplots(figsize=(7.5, 3.6))
        w_used = 0
        for dispatcher in dispatchers:
            frame = series[series["dispatcher"] == dispatcher]
            if frame.empty:
                continue
            mean = frame.groupby("t_s")["throughput_per_min"].mean()
            m = len(mean)
            w = max(1, min(5, m // 4)) if m >= 4 else 0
            w_used = max(w_used, w)
            smooth = welch_average(list(mean.to_numpy()), w)
            kwargs = palette(dispatcher)
            ax.plot(mean.index, mean.to_numpy(), color=kwargs["color"], alpha=0.25, linewidth=0.8)
            ax.plot(mean.index[: len(smooth)], smooth, label=dispatcher, **kwargs)
        if warmup_s:
            ax.axvline(warmup_s, color="#c0392b", linewidth=1.2, linestyle="--")
            ax.annotate(
                f"warm-up {warmup_s:g} s",
                xy=(warmup_s, 0.02),
                xycoords=("data", "axes fraction"),
                ha="left",
                va="bottom",
                fontsize=8,
                color="#c0392b",
                xytext=(3, 0),
                textcoords="offset points",
            )
        ax.set_xlabel("simulated time (s)")
        ax.set_ylabel("throughput (assemblies per minute)")
        span = f", window {window_s:g} s" if window_s else ""
        ax.set_title(
            f"{scenario}: Welch plot (mean over seeds, moving average w={w_used}{span}; "
            "faint: unsmoothed)"
        )
        ax.set_ylim(bottom=0)
        ax.legend(loc="lower right", framealpha=0.9)
    return fig


def plant_heat(
    layout: Layout,
    heat: Mapping[str, Mapping[int, float]],
    *,
    scenario: str,
) -> Figure:
    """The plant drawn once per dispatcher, with where its AGVs spent their time.

    Args:
        layout: the scenario's layout.
        heat: dispatcher -> node index -> share of all AGV time there (%), mean over seeds.
        scenario: for the title.
    """
    names = list(heat) or [""]
    columns = min(3, len(names))
    rows = math.ceil(len(names) / columns)
    top = max((max(h.values(), default=0.0) for h in heat.values()), default=0.0)
    low = min((v for h in heat.values() for v in h.values() if v > 0), default=None)
    with style():
        fig, axes = plt.subplots(rows, columns, figsize=(5.6 * columns, 4.6 * rows), squeeze=False)
        for ax, name in zip(axes.flat, names, strict=False):
            draw_plant(
                ax,
                layout,
                node_heat=heat.get(name) or None,
                heat_max=top or None,
                heat_min=low,
                colorbar=False,
            )
            ax.set_title(name)
            ax.grid(False)
        for ax in list(axes.flat)[len(names) :]:
            ax.set_axis_off()
        if top > 0:
            heat_colorbar(
                fig, list(axes.flat), heat_max=top, heat_min=low, label="share of AGV time (%)"
            )
        fig.suptitle(
            f"{scenario}: where the AGVs spent their time (mean over seeds; log colour scale)",
            fontsize=10,
        )
    return fig


def save(fig: Figure, path: Path) -> None:
    """Write ``fig`` as PNG and close it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with style():
        fig.savefig(path, format="png")
    plt.close(fig)


TRAINING_CURVE = "training.csv"
"""The file a run that trained outside the simulation (the deep-RL baselines) leaves beside
its summary: one row per finished training episode (``learners.ppo.write_curve``)."""


def training_curves_of(directories: Sequence[Path]) -> pd.DataFrame:
    """Every ``TRAINING_CURVE`` row of the run ``directories``, with the run's dispatcher and
    seed read from its ``summary.json``; episodes without a score (the warm start's row) are
    left out."""
    frames = []
    for directory in directories:
        path = Path(directory) / TRAINING_CURVE
        if not path.is_file():
            continue
        try:
            frame = pd.read_csv(path)
            summary = pd.read_json(Path(directory) / "summary.json", typ="series")
        except (OSError, ValueError):
            continue  # a damaged file: the report goes on without this curve
        frame = frame.dropna(subset=["score"])
        frame = frame[frame["episode"] > 0]
        if frame.empty:
            continue
        frames.append(frame.assign(dispatcher=summary["dispatcher"], seed=int(summary["seed"])))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def training_curves(
    curves: pd.DataFrame, *, scenario: str, palette: Palette, score_label: str
) -> Figure:
    """The score of each training episode against the decisions trained so far, one line per
    dispatcher and training seed (the deep-RL baselines, which train outside the run)."""
    with style():
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        for (dispatcher, seed), frame in curves.groupby(["dispatcher", "seed"], sort=True):
            ordered = frame.sort_values("decisions")
            kwargs = {**palette(str(dispatcher)), "marker": "."}
            ax.plot(
                ordered["decisions"], ordered["score"], label=f"{dispatcher} seed {seed}", **kwargs
            )
        ax.set_xlabel("decisions trained")
        ax.set_ylabel(score_label)
        ax.set_title(f"{scenario}: training episodes (sampled actions, training seeds)")
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
    return fig
