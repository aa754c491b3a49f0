"""Drawing a plant: the guide paths of a layout, its stations, machines and warehouse.

``draw_plant`` draws onto a matplotlib ``Axes`` any layout :func:`fms.layout.load_layout`
accepts: guide-path segments as lines with one arrow per straight run showing the one-way
direction, stations as labelled markers, each machine ``Mi`` as a box beside its stations
``Di`` and ``Pi``, and the warehouse's parts and assemblies stores beside ``Load`` and
``Unload``. The boxes are placed from the layout's geometry so that none covers a node, a
guide path or another box (:func:`plant_boxes`). Optional overlays: a heat map of a per-node
quantity (where AGVs spent their time), AGV markers with their loads, and buffer levels at
the stations.

This is a view of :mod:`fms.layout`, not part of the model: no model module imports it. It
lives in ``fms`` because both its users sit on top of ``fms``: the report's figures
(``reports``) and the environments' ``render()`` (``fms.envs``). It depends only on
:mod:`fms.layout` and matplotlib (no pandas, no run files), and never changes global
matplotlib state.
"""

from __future__ import annotations

import functools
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
    "plant_boxes",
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


Rect = tuple[float, float, float, float]
"""An axis-aligned rectangle ``(x0, y0, x1, y1)`` in layout coordinates."""

MACHINE_BOX = (1.3, 0.9)
"""Width and height of a machine's box, in units of the layout's typical edge length."""
STORE_BOX = (2.4, 0.9)
"""Width and height of each warehouse store's box (parts, assemblies), in the same units."""
_SCALES = (1.0, 0.8, 0.6, 0.45)  # a box shrinks to these fractions before it gives up
_CLEARANCE = 0.15  # free space kept around a box (units): markers and arrows have a size
_REACH = 4.0  # how far from where it belongs a box may move (units)
_STEP = 0.25  # the grid of candidate centres (units)


def _machine_anchor(layout: Layout, i: int) -> tuple[float, float]:
    """Where machine ``Mi`` belongs: the corner its two stations share, ``(x of Pi, y of
    Di)`` (in the paper's plant the machine sits between its drop-off on a vertical path and
    its pick-up on a horizontal one); if that corner is a station itself, halfway between
    them."""
    dx, dy = layout.xy[layout.stations[f"D{i}"]]
    px, py = layout.xy[layout.stations[f"P{i}"]]
    corner = (px, dy)
    if corner in ((dx, dy), (px, py)):
        return ((dx + px) / 2, (dy + py) / 2)
    return corner


def _segment_meets(rect: Rect, p: tuple[float, float], q: tuple[float, float]) -> bool:
    """Whether the segment ``p``-``q`` meets ``rect`` (Liang-Barsky clipping)."""
    x0, y0, x1, y1 = rect
    dx, dy = q[0] - p[0], q[1] - p[1]
    low, high = 0.0, 1.0
    for den, num in ((-dx, p[0] - x0), (dx, x1 - p[0]), (-dy, p[1] - y0), (dy, y1 - p[1])):
        if den == 0.0:
            if num < 0.0:
                return False  # parallel to this side and outside it
            continue
        t = num / den
        if den < 0.0:
            low = max(low, t)
        else:
            high = min(high, t)
        if low > high:
            return False
    return True


def _overlaps(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@functools.cache
def _offsets(reach: int) -> list[tuple[int, int]]:
    """Grid offsets within ``reach`` steps, nearest first (ties in a fixed order)."""
    grid = [
        (i, j)
        for i in range(-reach, reach + 1)
        for j in range(-reach, reach + 1)
        if i * i + j * j <= reach * reach
    ]
    return sorted(grid, key=lambda o: (o[0] * o[0] + o[1] * o[1], abs(o[1]), o[0], o[1]))


def _free_spot(
    anchor: tuple[float, float],
    size: tuple[float, float],
    segments: Sequence[tuple[tuple[float, float], tuple[float, float]]],
    taken: Sequence[Rect],
    unit: float,
) -> Rect | None:
    """The largest box of ``size`` (scaled by ``_SCALES``) nearest ``anchor`` that keeps
    ``_CLEARANCE`` from every segment and every box in ``taken``; None if there is none
    within ``_REACH``."""
    gap = _CLEARANCE * unit
    step = _STEP * unit
    offsets = _offsets(round(_REACH / _STEP))
    for scale in _SCALES:
        half_w, half_h = size[0] * scale * unit / 2, size[1] * scale * unit / 2
        # Only the segments that can reach the search area are tested.
        span_x, span_y = _REACH * unit + half_w + gap, _REACH * unit + half_h + gap
        near = [
            (p, q)
            for p, q in segments
            if min(p[0], q[0]) <= anchor[0] + span_x
            and max(p[0], q[0]) >= anchor[0] - span_x
            and min(p[1], q[1]) <= anchor[1] + span_y
            and max(p[1], q[1]) >= anchor[1] - span_y
        ]
        for i, j in offsets:
            x, y = anchor[0] + i * step, anchor[1] + j * step
            padded = (x - half_w - gap, y - half_h - gap, x + half_w + gap, y + half_h + gap)
            if any(_overlaps(padded, box) for box in taken):
                continue
            if any(_segment_meets(padded, p, q) for p, q in near):
                continue
            return (x - half_w, y - half_h, x + half_w, y + half_h)
    return None


def plant_boxes(layout: Layout) -> dict[str, Rect | None]:
    """Where the boxes of ``layout`` are drawn: ``"M1"``..``"Mn"``, ``"Parts"`` and
    ``"Assemblies"`` -> the box's rectangle, or None if no free space was found near its
    stations (then a machine's name is drawn alone, and a store is named only by its
    station's label).

    Each box goes where it belongs (machine ``Mi`` at :func:`_machine_anchor`, the parts
    store 1.4 units from ``Load`` towards ``Unload`` and the assemblies store as far from
    ``Unload`` towards ``Load``, at most 30 % of the way) if that leaves every node, guide
    path and earlier box clear; otherwise at the nearest point of a grid (quarter units,
    within four units) that does, shrinking to 45 % of its size before giving up. Machines
    are placed first, in order.

    The result depends on the layout alone and is cached, as ``render()`` draws it per frame.
    """
    return dict(_placed(layout))


@functools.lru_cache(maxsize=16)
def _placed(layout: Layout) -> tuple[tuple[str, Rect | None], ...]:
    unit = _unit(layout)
    segments = [
        (layout.xy[a], layout.xy[b])
        for a, successors in enumerate(layout.successors)
        for b in successors
    ]
    # A node without edges cannot occur (every node has one out and one in), so the
    # segments cover the nodes too.
    wanted: list[tuple[str, tuple[float, float], tuple[float, float]]] = [
        (f"M{i}", _machine_anchor(layout, i), MACHINE_BOX) for i in range(1, layout.n_types + 1)
    ]
    load_xy = layout.xy[layout.stations["Load"]]
    unload_xy = layout.xy[layout.stations["Unload"]]
    towards = _away(unload_xy, load_xy)
    # Each store a little way towards the other station, but never past the middle.
    store = min(1.4 * unit, 0.3 * math.dist(load_xy, unload_xy))
    wanted.append(
        ("Parts", (load_xy[0] + towards[0] * store, load_xy[1] + towards[1] * store), STORE_BOX)
    )
    wanted.append(
        (
            "Assemblies",
            (unload_xy[0] - towards[0] * store, unload_xy[1] - towards[1] * store),
            STORE_BOX,
        )
    )
    boxes: dict[str, Rect | None] = {}
    for name, anchor, size in wanted:
        taken = [box for box in boxes.values() if box is not None]
        boxes[name] = _free_spot(anchor, size, segments, taken, unit)
    return tuple(boxes.items())


def _centre(box: Rect) -> tuple[float, float]:
    return ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)


def machine_centres(layout: Layout) -> list[tuple[float, float]]:
    """Where machine ``Mi`` is drawn, for i = 1..n: the centre of its box
    (:func:`plant_boxes`), or where it belongs if it has no box."""
    boxes = plant_boxes(layout)
    centres = []
    for i in range(1, layout.n_types + 1):
        box = boxes[f"M{i}"]
        centres.append(_centre(box) if box is not None else _machine_anchor(layout, i))
    return centres


def _box(ax: Axes, box: Rect, label: str) -> None:
    width, height = box[2] - box[0], box[3] - box[1]
    pad = min(width, height) * 0.15
    ax.add_patch(
        FancyBboxPatch(
            (box[0] + pad, box[1] + pad),
            width - 2 * pad,
            height - 2 * pad,
            boxstyle=f"round,pad={pad}",
            facecolor=MACHINE_COLOUR,
            edgecolor="#2b2b2b",
            linewidth=0.8,
            zorder=2,
        )
    )
    x, y = _centre(box)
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


_SIDES = [(math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)) for k in range(8)]


def _label_side(
    station: tuple[float, float],
    owner: tuple[float, float],
    segments: Sequence[tuple[tuple[float, float], tuple[float, float]]],
    boxes: Sequence[Rect],
    unit: float,
) -> tuple[float, float]:
    """The direction of a station's label: away from its box, or the nearest of the eight
    compass directions to that whose spot (0.55 units out) is clear of paths and boxes."""
    away = _away(station, owner)
    sides = [away, *sorted(_SIDES, key=lambda d: -(d[0] * away[0] + d[1] * away[1]))]
    near = 0.25 * unit
    for ux, uy in sides:
        x, y = station[0] + ux * 0.55 * unit, station[1] + uy * 0.55 * unit
        spot = (x - near, y - near, x + near, y + near)
        if not any(_overlaps(spot, box) for box in boxes) and not any(
            _segment_meets(spot, p, q) for p, q in segments
        ):
            return ux, uy
    return away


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

    boxes = plant_boxes(layout)
    owner: dict[str, tuple[float, float]] = {}
    for i, centre in enumerate(machine_centres(layout), 1):
        owner[f"D{i}"] = owner[f"P{i}"] = centre
    load_xy = layout.xy[layout.stations["Load"]]
    unload_xy = layout.xy[layout.stations["Unload"]]
    # A station's label goes on the side away from its box; a store without a box puts it
    # away from the other warehouse station.
    owner["Load"], owner["Unload"] = unload_xy, load_xy
    for name, box in boxes.items():
        if box is not None:
            _box(ax, box, name)
            if name == "Parts":
                owner["Load"] = _centre(box)
            elif name == "Assemblies":
                owner["Unload"] = _centre(box)
        elif name.startswith("M"):
            # No room for the box anywhere near: the machine's name alone, where it belongs.
            x, y = owner[f"D{name[1:]}"]
            ax.text(x, y, name, ha="center", va="center", fontsize=_FONT, style="italic")
    parts, assemblies = boxes["Parts"], boxes["Assemblies"]
    if parts is not None and assemblies is not None:
        (x0, y0), (x1, y1) = _centre(parts), _centre(assemblies)
        middle = ((x0 + x1) / 2, (y0 + y1) / 2)
        near = 0.3 * unit
        around = (middle[0] - near, middle[1] - near, middle[0] + near, middle[1] + near)
        # The word goes between the two stores only where it covers no path.
        if not any(_segment_meets(around, p, q) for p, q in segments):
            ax.text(
                *middle, "Warehouse", ha="center", va="center", fontsize=_FONT - 1, style="italic"
            )

    if node_heat:
        _draw_heat(ax, layout, node_heat, unit, heat_max, heat_min, heat_label, colorbar)

    levels = dict(buffers or {})
    drawn = [box for box in boxes.values() if box is not None]
    for name, node in layout.stations.items():
        x, y = layout.xy[node]
        ax.scatter([x], [y], marker="o", s=22, color=_STATION_COLOUR, zorder=5)
        ux, uy = _label_side((x, y), owner[name], segments, drawn, unit)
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

    xs = [p[0] for p in layout.xy] + [x for box in drawn for x in (box[0], box[2])]
    ys = [p[1] for p in layout.xy] + [y for box in drawn for y in (box[1], box[3])]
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
