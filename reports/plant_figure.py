"""Drawing a plant: the guide paths of a layout, its stations, machines and warehouse.

``draw_plant`` draws onto a matplotlib ``Axes`` any layout :func:`fms.layout.load_layout`
accepts: guide-path segments as lines with one arrow per straight run showing the one-way
direction, stations as labelled markers, each machine ``Mi`` as a box beside its stations
``Di`` and ``Pi``, and the warehouse's parts and assemblies stores beside ``Load`` and
``Unload``. Optional overlays: a heat map of a per-node quantity (where AGVs spent their time),
AGV markers with their loads, and buffer levels at the stations.

It depends only on :mod:`fms.layout` and matplotlib (no pandas, no run files), so both the
report and an environment's ``render()`` can use it. It never changes global matplotlib state.
"""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Mapping, Sequence

from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colorbar import Colorbar
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.patches import FancyBboxPatch

from fms.layout import Layout

__all__ = [
    "HEAT_DECADES",
    "MACHINE_COLOUR",
    "PATH_COLOUR",
    "draw_plant",
    "heat_colorbar",
    "heat_norm",
    "machine_centres",
]

PATH_COLOUR = "#4a4a4a"
"""Colour of the guide paths."""
MACHINE_COLOUR = "#9fd8e6"
"""Fill of the machine and store boxes (the paper's figure draws them cyan)."""
_STATION_COLOUR = "#1f4e79"
_EMPTY_AGV = "#ffffff"
_PART_AGV = "#2c7bb6"
_ASSEMBLY_AGV = "#e66101"
_HEAT_MAP = "YlOrRd"
_FONT = 8.0


def _unit(layout: Layout) -> float:
    """The layout's typical edge length, the scale of every mark drawn."""
    lengths = [
        math.dist(layout.xy[a], layout.xy[b])
        for a, successors in enumerate(layout.successors)
        for b in successors
    ]
    return statistics.median(lengths) if lengths else 1.0


def machine_centres(layout: Layout) -> list[tuple[float, float]]:
    """Where machine ``Mi`` is drawn, for i = 1..n: beside both ``Di`` and ``Pi``.

    The box goes at the corner the two stations share, ``(x of Pi, y of Di)`` (in the paper's
    plant the machine sits between its drop-off on a vertical path and its pick-up on a
    horizontal one); if that corner is a station itself, halfway between them, pushed one
    unit off the path.
    """
    unit = _unit(layout)
    centres = []
    for i in range(1, layout.n_types + 1):
        dx, dy = layout.xy[layout.stations[f"D{i}"]]
        px, py = layout.xy[layout.stations[f"P{i}"]]
        corner = (px, dy)
        if corner in ((dx, dy), (px, py)):
            mx, my = (dx + px) / 2, (dy + py) / 2
            length = math.hypot(px - dx, py - dy) or 1.0
            corner = (mx - (py - dy) / length * unit, my + (px - dx) / length * unit)
        centres.append(corner)
    return centres


def _box(ax: Axes, centre: tuple[float, float], width: float, height: float, label: str) -> None:
    x, y = centre
    pad = min(width, height) * 0.15
    ax.add_patch(
        FancyBboxPatch(
            (x - width / 2 + pad, y - height / 2 + pad),
            width - 2 * pad,
            height - 2 * pad,
            boxstyle=f"round,pad={pad}",
            facecolor=MACHINE_COLOUR,
            edgecolor="#2b2b2b",
            linewidth=0.8,
            zorder=2,
        )
    )
    ax.text(x, y, label, ha="center", va="center", fontsize=_FONT, zorder=3)


def _straight_runs(layout: Layout) -> list[list[int]]:
    """The guide paths as maximal straight runs of edges (node lists), for one arrow each."""
    indegree = [0] * len(layout.node_ids)
    for successors in layout.successors:
        for b in successors:
            indegree[b] += 1
    heading = layout.edge_heading

    def passes_through(node: int, incoming: int) -> bool:
        # A node in the middle of a straight run: one way in, one way on, no turn.
        return (
            indegree[node] == 1
            and len(layout.successors[node]) == 1
            and heading[(node, layout.successors[node][0])] == incoming
        )

    incoming_heading: dict[int, int] = {}
    for (_, b), h in heading.items():
        if indegree[b] == 1:
            incoming_heading[b] = h
    runs = []
    for (a, b), h in heading.items():
        if a in incoming_heading and passes_through(a, incoming_heading[a]):
            continue  # not the start of a run
        run = [a, b]
        while passes_through(run[-1], h) and len(run) <= len(layout.node_ids):
            run.append(layout.successors[run[-1]][0])
        runs.append(run)
    return runs


def _arrow(ax: Axes, layout: Layout, run: Sequence[int], unit: float) -> None:
    points = [layout.xy[node] for node in run]
    lengths = [math.dist(p, q) for p, q in itertools.pairwise(points)]
    half = sum(lengths) / 2
    for (p, q), length in zip(itertools.pairwise(points), lengths, strict=True):
        if half <= length:
            f = half / length if length else 0.0
            mx, my = p[0] + (q[0] - p[0]) * f, p[1] + (q[1] - p[1]) * f
            ux, uy = (q[0] - p[0]) / length, (q[1] - p[1]) / length
            reach = unit * 0.3
            ax.annotate(
                "",
                xy=(mx + ux * reach, my + uy * reach),
                xytext=(mx - ux * reach, my - uy * reach),
                arrowprops={
                    "arrowstyle": "-|>,head_length=0.6,head_width=0.3",
                    "color": PATH_COLOUR,
                    "linewidth": 0.8,
                    "shrinkA": 0,
                    "shrinkB": 0,
                },
                zorder=2,
            )
            return
        half -= length


def _away(point: tuple[float, float], origin: tuple[float, float]) -> tuple[float, float]:
    dx, dy = point[0] - origin[0], point[1] - origin[1]
    length = math.hypot(dx, dy)
    return (dx / length, dy / length) if length else (0.0, 1.0)


HEAT_DECADES = 4.0
"""The colour scale of ``node_heat`` spans at most this many decades below its top."""


def heat_norm(heat_max: float, heat_min: float | None = None) -> LogNorm:
    """The colour scale of ``node_heat``: logarithmic from ``heat_min`` to ``heat_max``.

    AGVs idle for seconds where they wait but pass a location in milliseconds; on a log
    scale both show. The scale starts at the smallest value drawn, but at most
    ``HEAT_DECADES`` below the top (smaller values are left out).
    """
    floor = heat_max * 10.0**-HEAT_DECADES
    low = floor if heat_min is None else max(floor, min(heat_min, heat_max / 2))
    return LogNorm(vmin=low, vmax=heat_max)


def heat_colorbar(
    fig: Figure,
    axes: Axes | Sequence[Axes],
    *,
    heat_max: float,
    heat_min: float | None = None,
    label: str,
) -> Colorbar:
    """One colour bar for drawings made with ``colorbar=False`` and a shared scale."""
    import matplotlib as mpl

    mappable = ScalarMappable(norm=heat_norm(heat_max, heat_min), cmap=mpl.colormaps[_HEAT_MAP])
    bar = fig.colorbar(mappable, ax=axes, fraction=0.03, pad=0.02)
    bar.set_label(label, fontsize=_FONT)
    bar.ax.tick_params(labelsize=_FONT - 1)
    return bar


def _draw_heat(
    ax: Axes,
    layout: Layout,
    node_heat: Mapping[int, float],
    unit: float,
    heat_max: float | None,
    heat_min: float | None,
    heat_label: str,
    colorbar: bool,
) -> None:
    import matplotlib as mpl

    positive = [value for value in node_heat.values() if value > 0]
    if not positive:
        return
    top = heat_max if heat_max is not None and heat_max > 0 else max(positive)
    norm = heat_norm(top, heat_min if heat_min is not None else min(positive))
    low = float(norm.vmin)  # type: ignore[arg-type]
    items = [(node, value) for node, value in sorted(node_heat.items()) if value >= low]
    cmap = mpl.colormaps[_HEAT_MAP]
    xs = [layout.xy[node][0] for node, _ in items]
    ys = [layout.xy[node][1] for node, _ in items]
    values = [min(value, top) for _, value in items]
    # Marker area grows with the value, so the hot spots read in grey-scale print too.
    sizes = [10.0 + 110.0 * float(norm(value)) for value in values]
    scatter = ax.scatter(
        xs,
        ys,
        c=values,
        s=sizes,
        cmap=cmap,
        norm=norm,
        edgecolors="#7f2704",
        linewidths=0.4,
        alpha=0.9,
        zorder=4,
    )
    if colorbar:
        figure = ax.get_figure()
        assert figure is not None
        bar = figure.colorbar(scatter, ax=ax, fraction=0.035, pad=0.02)
        bar.set_label(heat_label, fontsize=_FONT)
        bar.ax.tick_params(labelsize=_FONT - 1)


def _draw_agvs(ax: Axes, layout: Layout, agvs: Sequence[tuple[int, int]], unit: float) -> None:
    n = layout.n_types
    at_node: dict[int, int] = {}
    for number, (node, load) in enumerate(agvs):
        k = at_node.get(node, 0)
        at_node[node] = k + 1
        x, y = layout.xy[node]
        # AGVs sharing a location are fanned out so each stays visible.
        x += 0.35 * unit * k
        y += 0.35 * unit * k
        if load <= 0:
            face, text = _EMPTY_AGV, ""
        elif load <= n:
            face, text = _PART_AGV, str(load)
        else:
            face, text = _ASSEMBLY_AGV, f"A{load - n}"
        ax.scatter(
            [x],
            [y],
            marker="s",
            s=150,
            facecolors=face,
            edgecolors="#111111",
            linewidths=1.0,
            zorder=6,
        )
        ax.text(
            x,
            y,
            text or str(number),
            ha="center",
            va="center",
            fontsize=_FONT - 2,
            color="#111111" if load <= 0 else "#ffffff",
            zorder=7,
            fontweight="bold",
        )


def draw_plant(
    ax: Axes,
    layout: Layout,
    *,
    node_heat: Mapping[int, float] | None = None,
    agvs: Sequence[tuple[int, int]] | None = None,
    buffers: Mapping[str, int] | None = None,
    heat_max: float | None = None,
    heat_min: float | None = None,
    heat_label: str = "AGV time at location (s)",
    colorbar: bool = True,
) -> None:
    """Draw ``layout`` onto ``ax``, with optional overlays.

    Args:
        ax: the axes to draw on; its aspect is set equal and its frame hidden.
        layout: a layout from :func:`fms.layout.load_layout`.
        node_heat: node index -> a non-negative quantity (e.g. seconds AGVs spent there),
            drawn as coloured discs whose colour and size grow with the value on a
            logarithmic scale from the smallest value to the largest, at most four decades
            (``HEAT_DECADES``); values further below are left out.
        agvs: one ``(node index, load status)`` per AGV, drawn as squares: load status 0 is
            empty (white, numbered by AGV), 1..n carries part i (blue, "i"), n+1..2n
            carries assembly i (orange, "Ai").
        buffers: station name -> buffer level to print beside the station, e.g.
            ``{"D1": 2, "P3": 1}``.
        heat_max: the value at the top of the colour scale (default: the largest value),
            to share one scale across several drawings.
        heat_min: the value at the bottom of the scale (default: the smallest value).
        heat_label: the colour bar's label.
        colorbar: whether to add a colour bar for ``node_heat``.
    """
    unit = _unit(layout)
    segments = [
        (layout.xy[a], layout.xy[b])
        for a, successors in enumerate(layout.successors)
        for b in successors
    ]
    ax.add_collection(
        LineCollection(segments, colors=PATH_COLOUR, linewidths=1.2, zorder=1, capstyle="round")
    )
    for run in _straight_runs(layout):
        _arrow(ax, layout, run, unit)

    centres = machine_centres(layout)
    owner: dict[str, tuple[float, float]] = {}
    for i, centre in enumerate(centres, 1):
        _box(ax, centre, 1.3 * unit, 0.9 * unit, f"M{i}")
        owner[f"D{i}"] = owner[f"P{i}"] = centre
    load_xy = layout.xy[layout.stations["Load"]]
    unload_xy = layout.xy[layout.stations["Unload"]]
    towards = _away(unload_xy, load_xy)
    store = 1.4 * unit
    parts = (load_xy[0] + towards[0] * store, load_xy[1] + towards[1] * store)
    assemblies = (unload_xy[0] - towards[0] * store, unload_xy[1] - towards[1] * store)
    _box(ax, parts, 2.4 * unit, 0.9 * unit, "Parts")
    _box(ax, assemblies, 2.4 * unit, 0.9 * unit, "Assemblies")
    owner["Load"], owner["Unload"] = parts, assemblies
    middle = ((load_xy[0] + unload_xy[0]) / 2, (load_xy[1] + unload_xy[1]) / 2)
    ax.text(*middle, "Warehouse", ha="center", va="center", fontsize=_FONT - 1, style="italic")

    if node_heat:
        _draw_heat(ax, layout, node_heat, unit, heat_max, heat_min, heat_label, colorbar)

    levels = dict(buffers or {})
    for name, node in layout.stations.items():
        x, y = layout.xy[node]
        ax.scatter([x], [y], marker="o", s=22, color=_STATION_COLOUR, zorder=5)
        ux, uy = _away((x, y), owner[name])
        label = name if name not in levels else f"{name} [{levels[name]}]"
        ax.text(
            x + ux * 0.55 * unit,
            y + uy * 0.55 * unit,
            label,
            ha="center" if abs(ux) < 0.5 else ("left" if ux > 0 else "right"),
            va="center" if abs(uy) < 0.5 else ("bottom" if uy > 0 else "top"),
            fontsize=_FONT,
            color=_STATION_COLOUR,
            fontweight="bold",
            zorder=5,
        )

    if agvs:
        _draw_agvs(ax, layout, agvs, unit)

    xs = [p[0] for p in layout.xy]
    ys = [p[1] for p in layout.xy]
    margin = 1.5 * unit
    ax.set_xlim(min(xs) - margin, max(xs) + margin)
    ax.set_ylim(min(ys) - margin, max(ys) + margin)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)
    # A scale bar of two units, bottom right, so distances can be read off in print.
    bar = 2 * unit
    x1, y0 = max(xs) + margin * 0.8, min(ys) - margin * 0.8
    ax.plot([x1 - bar, x1], [y0, y0], color="#111111", linewidth=2, zorder=5)
    ax.text(
        x1 - bar / 2,
        y0 + unit * 0.15,
        f"{bar:g} {layout.units}",
        ha="center",
        va="bottom",
        fontsize=_FONT - 1,
    )
