"""Drawing the plant: paths with one arrow per straight run, stations, machines, overlays."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pytest
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.text import Annotation

from fms.layout import Layout, load_layout
from reports.plant_figure import _straight_runs, draw_plant, machine_centres

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def layout() -> Layout:
    return load_layout("paper")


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
        "from fms.layout import load_layout\nfrom reports.plant_figure import draw_plant\n"
        "fig, ax = plt.subplots(); draw_plant(ax, load_layout('paper'), agvs=[(0, 1)])\n"
        "print('pandas' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert done.stdout.strip() == "False"
