"""Fixtures shared by the test packages: a user's own plant, as a new user would write one."""

from __future__ import annotations

import os

# One BLAS thread, as the command line has (fms_bench/__init__.py): before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from dataclasses import dataclass
from pathlib import Path

import pytest

from fms.layout import Layout, load_layout
from fms.scenario import Scenario, load_scenario

RING_WIDTH, RING_HEIGHT = 11, 8
"""The user plant is one clockwise loop round an 11 x 8 grid of 10 m cells: 34 locations."""

USER_STATIONS = {
    "Load": "x0y30",
    "Unload": "x0y60",
    "D1": "x30y70",
    "P1": "x50y70",
    "D2": "x100y50",
    "P2": "x100y20",
    "D3": "x70y0",
    "P3": "x40y0",
}
"""Three machines on the loop; the warehouse on its west side."""


def ring_nodes() -> list[tuple[int, int]]:
    """The loop's locations in driving order (clockwise, from the south-west corner)."""
    w, h = RING_WIDTH - 1, RING_HEIGHT - 1
    west = [(0, y) for y in range(h + 1)]
    north = [(x, h) for x in range(1, w + 1)]
    east = [(w, y) for y in range(h - 1, -1, -1)]
    south = [(x, 0) for x in range(w - 1, 0, -1)]
    return west + north + east + south


def user_layout_toml(stations: dict[str, str] | None = None) -> str:
    """A layout file in the format of ``fms/data/paper-layout.toml``: a 34-location loop."""
    cells = ring_nodes()
    ids = [f"x{10 * x}y{10 * y}" for x, y in cells]
    lines = [
        'name = "user-ring"',
        'description = "A user plant: 3 machines on a one-way loop, 34 locations"',
        'units = "m"',
        "nodes = [",
        *(
            f'  {{ id = "{nid}", x = {10.0 * x}, y = {10.0 * y} }},'
            for nid, (x, y) in zip(ids, cells, strict=True)
        ),
        "]",
        "edges = [",
        *(f'  ["{a}", "{b}"],' for a, b in zip(ids, ids[1:] + ids[:1], strict=True)),
        "]",
        "[stations]",
        *(f'{name} = "{node}"' for name, node in (stations or USER_STATIONS).items()),
    ]
    return "\n".join(lines) + "\n"


USER_SCENARIO = """\
name = "user-plant"
layout = "user-layout.toml"

[arrivals]
part_mix = [0.3, 0.3, 0.4]

[machines]
assembly_mean_s = [20.0, 20.0, 20.0]

[agvs]
count = 2
start = []
"""
"""A complete user scenario (no ``extends``) on the user layout."""


@dataclass(frozen=True)
class UserPlant:
    """Where the user plant's files are.

    Attributes:
        folder: the folder holding both files.
        layout: the layout file (34 locations, 3 machines).
        scenario: a valid scenario file on that layout (2 AGVs, default starts).
    """

    folder: Path
    layout: Path
    scenario: Path

    def write_scenario(self, name: str, text: str) -> Path:
        """Write another scenario file beside the layout; return its path."""
        path = self.folder / name
        path.write_text(text, encoding="utf-8")
        return path


@pytest.fixture
def user_plant(tmp_path: Path) -> UserPlant:
    """A user's own plant: 3 machines, 34 locations, and a scenario file that uses it."""
    folder = tmp_path / "plant"
    folder.mkdir()
    layout = folder / "user-layout.toml"
    layout.write_text(user_layout_toml(), encoding="utf-8")
    scenario = folder / "user-plant.toml"
    scenario.write_text(USER_SCENARIO, encoding="utf-8")
    return UserPlant(folder=folder, layout=layout, scenario=scenario)


@pytest.fixture(scope="module")
def layout() -> Layout:
    """The paper's layout (``fms/data/paper-layout.toml``)."""
    return load_layout("paper")


@pytest.fixture(scope="module")
def paper() -> Scenario:
    """The paper's scenario (a test module may name its own ``paper`` fixture instead)."""
    return load_scenario("paper")
