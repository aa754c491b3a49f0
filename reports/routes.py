"""Routes on a floor plan: a figure drawn from a run's own data, whatever its testbed.

A run's ``summary.json`` may hold ``routes``: the floor plan (``rooms``: rectangles of cells
with a label; ``doors``: rectangles of the gaps between them; ``marks``: labelled points such
as the trash cans and the Dump) and, per agent, its path of cells and a label (what it
served), with a caption. The trash task records the episode it plays frozen after a run, so
the figure is the learned policy as the paper's Figure 2 draws it. Nothing here knows what a
trash can is: the run says what to draw.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.figure import Figure as PlotFigure
from matplotlib.patches import Circle, Rectangle

from reports.figures import style

AGENT_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")
"""Agent 1 blue, agent 2 red, then green and purple."""


def draw_plan(ax: Axes, plan: Mapping[str, Any]) -> None:
    """The floor plan: rooms as outlined rectangles of cells, doorways, labelled marks."""
    xs: list[float] = []
    ys: list[float] = []
    for room in plan.get("rooms", []):
        x0, y0, x1, y1 = room["x0"], room["y0"], room["x1"], room["y1"]
        xs += [x0, x1]
        ys += [y0, y1]
        ax.add_patch(
            Rectangle(
                (x0 - 0.5, y0 - 0.5),
                x1 - x0 + 1,
                y1 - y0 + 1,
                facecolor="#f4f4f4",
                edgecolor="#333333",
                linewidth=1.6,
            )
        )
        if room.get("label"):
            ax.text(x0 - 0.4, y1 + 0.35, room["label"], fontsize=7, color="#555555", va="center")
    for door in plan.get("doors", []):
        ax.add_patch(
            Rectangle(
                (door["x0"] - 0.3, door["y0"] - 0.3),
                door["x1"] - door["x0"] + 0.6,
                door["y1"] - door["y0"] + 0.6,
                facecolor="#fbfbfb",
                edgecolor="none",
                zorder=2,
            )
        )
    for mark in plan.get("marks", []):
        ax.add_patch(
            Circle((mark["x"], mark["y"]), 0.44, facecolor="#ffe9a8", edgecolor="#8a6d00", zorder=3)
        )
        ax.text(mark["x"], mark["y"], mark["label"], ha="center", va="center", fontsize=6, zorder=4)
    if xs:
        ax.set_xlim(min(xs) - 1, max(xs) + 1)
        ax.set_ylim(max(ys) + 1, min(ys) - 1)  # y grows downwards, as on the plan
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def draw_paths(ax: Axes, paths: Sequence[Sequence[Sequence[int]]], labels: Sequence[str]) -> None:
    """Each agent's path as a line with arrows, offset a little per agent so that shared
    stretches stay visible, its start marked with a disc."""
    n = len(paths)
    for k, path in enumerate(paths):
        if not path:
            continue
        shift = (k - (n - 1) / 2) * 0.18
        xs = [cell[0] + shift for cell in path]
        ys = [cell[1] + shift for cell in path]
        colour = AGENT_COLOURS[k % len(AGENT_COLOURS)]
        label = labels[k] if k < len(labels) else f"agent {k + 1}"
        ax.plot(xs, ys, color=colour, linewidth=1.8, alpha=0.85, label=label, zorder=5)
        for i in range(len(xs) - 1):
            ax.annotate(
                "",
                xy=((xs[i] + xs[i + 1]) / 2, (ys[i] + ys[i + 1]) / 2),
                xytext=(xs[i], ys[i]),
                arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.2},
                zorder=6,
            )
        ax.plot(xs[0], ys[0], "o", color=colour, markersize=7, zorder=7)


def routes_figure(records: Sequence[Mapping[str, Any]]) -> tuple[PlotFigure, str] | None:
    """Per dispatcher, the routes of its lowest seed's run; the caption counts, over seeds,
    how often each dispatcher's agents ended with the labels of that run. None if no run
    recorded routes."""
    chosen: dict[str, Mapping[str, Any]] = {}
    labels: dict[str, Counter[tuple[str, ...]]] = {}
    for record in sorted(records, key=lambda r: int(r.get("seed") or 0)):
        routes = record.get("routes")
        if not isinstance(routes, Mapping):
            continue
        name = str(record.get("dispatcher"))
        chosen.setdefault(name, record)
        labels.setdefault(name, Counter())[tuple(routes.get("labels", []))] += 1
    if not chosen:
        return None
    n = len(chosen)
    cols = min(3, n)
    rows = -(-n // cols)
    with style():
        figure, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.9 * rows), squeeze=False)
        for ax in axes.flat[n:]:
            ax.set_visible(False)
        for ax, (name, record) in zip(axes.flat, chosen.items(), strict=False):
            routes = record["routes"]
            draw_plan(ax, routes.get("plan", {}))
            draw_paths(ax, routes.get("paths", []), routes.get("labels", []))
            ax.set_title(
                f"{name}, seed {record.get('seed')}: {routes.get('title', '')}", fontsize=8
            )
            ax.legend(
                loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2, fontsize=7, frameon=False
            )
        figure.tight_layout(h_pad=2.5)
    first = next(iter(chosen.values()))["routes"]
    counts = "; ".join(
        f"{name}: {counter[tuple(chosen[name]['routes'].get('labels', []))]} of "
        f"{sum(counter.values())} seeds"
        for name, counter in labels.items()
    )
    caption = (
        f"{first.get('caption', 'The routes the agents took')} Per dispatcher its lowest "
        f"seed; the seeds whose agents served as in the drawn one: {counts}."
    )
    return figure, caption
