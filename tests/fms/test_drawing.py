"""Drawing the plant: paths with one arrow per straight run, stations, boxes that cover
nothing, overlays; on the paper's layout and on a second one."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pytest
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.patches import FancyBboxPatch
from matplotlib.text import Annotation

from fms.drawing import _straight_runs, draw_plant, machine_centres, plant_boxes
from fms.layout import Layout, load_layout

ROOT = Path(__file__).resolve().parents[2]



def _texts(ax: plt.Axes) -> list[str]:
    return [t.get_text() for t in ax.texts if not isinstance(t, Annotation)]


def test_paths_stations_machines_and_one_arrow_per_straight_run(layout: Layout) -> None:
    fig, ax = plt.subplots()
    draw_plant(ax, layout)
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(lines) == 1 and len(lines[0].get_segments()) == len(layout.edge_heading)
    arrows = [t for t in ax.texts if isinstance(t, Annotation)]
    runs = {(layout.node_ids[r[0]], layout.node_ids[r[-1]]) for r in _straight_runs(layout)}
    # The paper's plant has 20 straight one-way runs between junctions and corners, e.g. the
    # middle line west from the warehouse exit, and x = 0 north and south of it.
    assert len(arrows) == len(runs) == 20
    assert {("x100y60", "x80y60"), ("x0y60", "x0y120"), ("x0y60", "x0y0")} <= runs
    assert {("x80y120", "x80y60"), ("x80y0", "x80y40"), ("x140y90", "x100y90")} <= runs
    labels = _texts(ax)
    for name in ("Load", "Unload", "D1", "D4", "P1", "P4", "M1", "M4", "Parts", "Assemblies"):
        assert name in labels
    assert "20 m" in labels  # the scale bar
    plt.close(fig)


def test_machines_sit_beside_their_stations(layout: Layout) -> None:
    assert machine_centres(layout) == [(50.0, 110.0), (10.0, 110.0), (10.0, 10.0), (50.0, 10.0)]


def test_overlays_heat_agvs_and_buffers(layout: Layout) -> None:
    fig, ax = plt.subplots()
    unload = layout.stations["Unload"]
    heat = {unload: 50.0, layout.stations["D1"]: 5.0, 0: 1e-9}
    n = layout.n_types
    agvs = [(unload, 0), (unload, 2), (layout.stations["D1"], n + 3)]
    draw_plant(ax, layout, node_heat=heat, agvs=agvs, buffers={"D1": 2, "P3": 1})
    labels = _texts(ax)
    assert "D1 [2]" in labels and "P3 [1]" in labels and "D2" in labels
    # AGV markers: empty AGV 0 numbered, part 2, assembly 3.
    assert "0" in labels and "2" in labels and "A3" in labels
    heat_points = [
        c for c in ax.collections if isinstance(c, PathCollection) and c.get_array() is not None
    ]
    assert len(heat_points) == 1
    assert heat_points[0].get_offsets().shape[0] == 2  # type: ignore[union-attr]  # 1e-9 is below the four decades shown
    assert len(fig.axes) == 2  # the colour bar
    plt.close(fig)


def test_it_needs_no_pandas() -> None:
    code = (
        "import sys, matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt\n"
        "from fms.layout import load_layout\nfrom fms.drawing import draw_plant\n"
        "fig, ax = plt.subplots(); draw_plant(ax, load_layout('paper'), agvs=[(0, 1)])\n"
        "print('pandas' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert done.stdout.strip() == "False"


# --- boxes placed from the layout's geometry ----------------------------------------------

THREE_CELL = Path(__file__).parent / "data" / "three-cell-layout.toml"


def _drawn_boxes(ax: plt.Axes) -> list[tuple[str, tuple[float, float, float, float]]]:
    """Each box patch on ``ax`` with the label at its centre, as (x0, y0, x1, y1)."""
    out = []
    for patch in ax.patches:
        if not isinstance(patch, FancyBboxPatch):
            continue
        e = patch.get_path().get_extents()
        centre = ((e.x0 + e.x1) / 2, (e.y0 + e.y1) / 2)
        label = next(t.get_text() for t in ax.texts if t.get_position() == centre)
        out.append((label, (e.x0, e.y0, e.x1, e.y1)))
    return out


def _inside(point: tuple[float, float], box: tuple[float, float, float, float]) -> bool:
    return box[0] <= point[0] <= box[2] and box[1] <= point[1] <= box[3]


@pytest.mark.parametrize("source", ["paper", THREE_CELL], ids=["paper", "three-cell"])
def test_no_box_covers_a_node_a_path_or_another_box(source: str | Path) -> None:
    layout = load_layout(source)
    fig, ax = plt.subplots()
    draw_plant(ax, layout)
    boxes = _drawn_boxes(ax)
    n = layout.n_types
    assert sorted(name for name, _ in boxes) == sorted(
        [f"M{i}" for i in range(1, n + 1)] + ["Parts", "Assemblies"]
    )
    # Every edge sampled at 1/40 of its length, so a box cannot slip between samples.
    samples = [
        (xa + (xb - xa) * k / 40, ya + (yb - ya) * k / 40)
        for a, successors in enumerate(layout.successors)
        for b in successors
        for (xa, ya), (xb, yb) in [(layout.xy[a], layout.xy[b])]
        for k in range(41)
    ]
    for name, box in boxes:
        covered = [p for p in samples if _inside(p, box)]
        assert covered == [], f"{name} covers the path at {covered[:3]}"
    for (a, box_a), (b, box_b) in itertools.combinations(boxes, 2):
        apart = (
            box_a[2] < box_b[0]
            or box_b[2] < box_a[0]
            or box_a[3] < box_b[1]
            or (box_b[3] < box_a[1])
        )
        assert apart, f"{a} and {b} overlap"
    # The boxes are the ones plant_boxes reports, and the axes show all of them.
    reported = plant_boxes(layout)
    for name, box in boxes:
        assert reported[name] == pytest.approx(box)
        assert ax.get_xlim()[0] < box[0] and box[2] < ax.get_xlim()[1]
        assert ax.get_ylim()[0] < box[1] and box[3] < ax.get_ylim()[1]
    plt.close(fig)


@pytest.mark.parametrize("source", ["paper", THREE_CELL], ids=["paper", "three-cell"])
def test_boxes_sit_beside_their_stations(source: str | Path) -> None:
    layout = load_layout(source)
    boxes = plant_boxes(layout)
    xy = {name: layout.xy[node] for name, node in layout.stations.items()}

    def centre(name: str) -> tuple[float, float]:
        box = boxes[name]
        assert box is not None
        return ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)

    unit = 10.0  # both layouts' typical edge length, in m
    for i in range(1, layout.n_types + 1):
        assert math.dist(centre(f"M{i}"), xy[f"D{i}"]) <= 2 * unit
        assert math.dist(centre(f"M{i}"), xy[f"P{i}"]) <= 2 * unit
    parts, assemblies = centre("Parts"), centre("Assemblies")
    assert math.dist(parts, xy["Load"]) < math.dist(parts, xy["Unload"])
    assert math.dist(assemblies, xy["Unload"]) < math.dist(assemblies, xy["Load"])


def test_on_the_second_layout_machines_sit_in_their_cells() -> None:
    # Where the stations alone put them, (x of Pi, y of Di) pushed off the line between
    # them, they would sit on the connectors at x = 20, 40 and the east column (x = 60).
    layout = load_layout(THREE_CELL)
    assert machine_centres(layout) == [(10.0, 15.0), (30.0, 15.0), (50.0, 15.0)]
    boxes = plant_boxes(layout)
    # The stores go west of the west column, beside Load (0, 20) and Unload (0, 10).
    for name in ("Parts", "Assemblies"):
        box = boxes[name]
        assert box is not None and box[2] < 0.0


def test_station_labels_keep_off_the_boxes() -> None:
    layout = load_layout(THREE_CELL)
    fig, ax = plt.subplots()
    draw_plant(ax, layout, buffers={"D1": 2})
    boxes = [box for _, box in _drawn_boxes(ax)]
    for text in ax.texts:
        if text.get_text() in ("Load", "Unload", "D1 [2]", "P1", "D2", "P3"):
            assert not any(_inside(text.get_position(), box) for box in boxes), text.get_text()
    plt.close(fig)


def test_a_box_with_no_room_anywhere_near_is_left_out() -> None:
    from fms.drawing import _free_spot

    # Horizontal paths half a unit apart over the whole search area: no box, however
    # shrunk, fits between two of them with its clearance.
    lines = [((-100.0, 5.0 * k), (100.0, 5.0 * k)) for k in range(-20, 21)]  # unit 10
    assert _free_spot((0.0, 0.0), (1.3, 0.9), lines, [], 10.0) is None
    # Two paths fewer in the middle, and the box fits in the gap, at its full size.
    gap = [line for line in lines if line[0][1] not in (0.0, 5.0)]
    box = _free_spot((0.0, 0.0), (1.3, 0.9), gap, [], 10.0)
    assert box == (-6.5, -2.0, 6.5, 7.0)


def test_a_machine_without_a_box_keeps_its_name(
    layout: Layout, monkeypatch: pytest.MonkeyPatch
) -> None:
    import fms.drawing

    placed = dict(plant_boxes(layout)) | {"M2": None}
    monkeypatch.setattr(fms.drawing, "plant_boxes", lambda _: placed)
    fig, ax = plt.subplots()
    draw_plant(ax, layout)
    assert sorted(_texts(ax)).count("M2") == 1
    assert [name for name, _ in _drawn_boxes(ax) if name.startswith("M")] == ["M1", "M3", "M4"]
    plt.close(fig)
