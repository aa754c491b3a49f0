"""Tests for fms.layout: the built-in paper layout, routing, and layout-file validation."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import pytest

from fms.layout import Heading, Layout, LayoutError, Turn, builtin_layouts, load_layout

STATION_XY = {
    "Load": (115.0, 90.0),
    "Unload": (115.0, 30.0),
    "D1": (40.0, 110.0),
    "D2": (0.0, 110.0),
    "D3": (0.0, 10.0),
    "D4": (40.0, 10.0),
    "P1": (50.0, 120.0),
    "P2": (10.0, 120.0),
    "P3": (10.0, 0.0),
    "P4": (50.0, 0.0),
}


@pytest.fixture(scope="module")
def paper() -> Layout:
    return load_layout("paper")


def _reaches_all(layout: Layout, start: int) -> bool:
    seen = {start}
    todo = [start]
    while todo:
        for v in layout.successors[todo.pop()]:
            if v not in seen:
                seen.add(v)
                todo.append(v)
    return len(seen) == len(layout.node_ids)


# --------------------------------------------------------------------------------------------
# The built-in layout


def test_builtin_layouts_lists_paper() -> None:
    assert "paper" in builtin_layouts()


def test_paper_has_100_nodes(paper: Layout) -> None:
    assert paper.name == "paper"
    assert len(paper.node_ids) == 100
    assert len(paper.xy) == len(paper.successors) == len(paper.branch) == 100
    assert len(set(paper.node_ids)) == 100
    assert len(set(paper.xy)) == 100
    assert Path(paper.source).name == "paper-layout.toml"


def test_paper_stations(paper: Layout) -> None:
    assert paper.n_types == 4
    assert set(paper.stations) == set(STATION_XY)
    for name, xy in STATION_XY.items():
        assert paper.xy[paper.stations[name]] == xy, name
    assert paper.node_ids[paper.stations["D1"]] == "x40y110"
    assert paper.node_ids[paper.stations["Load"]] == "x115y90"


def test_paper_is_strongly_connected(paper: Layout) -> None:
    for a in range(len(paper.node_ids)):
        assert _reaches_all(paper, a), paper.node_ids[a]


def test_paper_edge_headings(paper: Layout) -> None:
    i = paper.index
    assert paper.edge_heading[(i("x100y60"), i("x95y60"))] is Heading.WEST
    assert paper.edge_heading[(i("x0y60"), i("x0y70"))] is Heading.NORTH
    assert paper.edge_heading[(i("x40y60"), i("x40y50"))] is Heading.SOUTH
    assert paper.edge_heading[(i("x80y40"), i("x85y40"))] is Heading.EAST
    assert paper.edge_heading[(i("x80y30"), i("x80y40"))] is Heading.NORTH
    assert paper.edge_heading[(i("x80y50"), i("x80y40"))] is Heading.SOUTH
    assert len(paper.edge_heading) == 104


def test_paper_hand_computed_distances(paper: Layout) -> None:
    s = paper.stations
    # Load (115,90) W 3 to (100,90), S 6 to (100,60), W 4 to (80,60), W 4 to (40,60),
    # N 5 to (40,110).
    assert paper.distance[s["Load"]][s["D1"]] == 22
    # P4 (50,0) E 3 to (80,0), N 4 to (80,40), E 4 to (100,40), S 2 to (100,30),
    # E 3 to (115,30).
    assert paper.distance[s["P4"]][s["Unload"]] == 16
    # Unload (115,30) E 5 to (140,30), N 12 to (140,90), W 5 to (115,90).
    assert paper.distance[s["Unload"]][s["Load"]] == 22
    # Load W 3, S 6, W 4 to (80,60), W 8 to (0,60), N 5 to (0,110).
    assert paper.distance[s["Load"]][s["D2"]] == 26
    # D1 (40,110) N 1, E 4 to (80,120), S 8 to (80,40), E 4, S 2, E 3.
    assert paper.distance[s["D1"]][s["Unload"]] == 22


def test_paper_distance_diagonal_and_next_hop_self(paper: Layout) -> None:
    for a in range(len(paper.node_ids)):
        assert paper.distance[a][a] == 0
        assert paper.next_hop[a][a] == a
        assert paper.path(a, a) == [a]


def test_paper_paths_follow_edges(paper: Layout) -> None:
    s = paper.stations
    for a in s.values():
        for b in s.values():
            path = paper.path(a, b)
            assert path[0] == a and path[-1] == b
            assert len(path) == paper.distance[a][b] + 1
            for u, v in itertools.pairwise(path):
                assert v in paper.successors[u]
                assert (u, v) in paper.edge_heading


def test_paper_path_load_to_d1(paper: Layout) -> None:
    path = [paper.node_ids[v] for v in paper.path(paper.stations["Load"], paper.stations["D1"])]
    assert path[:4] == ["x115y90", "x110y90", "x105y90", "x100y90"]
    assert "x80y60" in path and "x40y60" in path
    assert path[-2:] == ["x40y100", "x40y110"]


def test_paper_next_hop_is_a_shortest_successor(paper: Layout) -> None:
    n = len(paper.node_ids)
    for a in range(n):
        for b in range(n):
            if a != b:
                hop = paper.next_hop[a][b]
                assert hop in paper.successors[a]
                assert paper.distance[hop][b] == paper.distance[a][b] - 1


def test_branch_at_x80y60_from_north(paper: Layout) -> None:
    node = paper.index("x80y60")
    south, west = paper.index("x80y50"), paper.index("x70y60")
    left, forward, right = paper.branch[node][Heading.SOUTH]
    assert (left, forward, right) == (-1, south, west)
    assert paper.turn_to(node, Heading.SOUTH, south) is Turn.FORWARD
    assert paper.turn_to(node, Heading.SOUTH, west) is Turn.RIGHT


def test_branch_at_x80y60_from_east(paper: Layout) -> None:
    node = paper.index("x80y60")
    south, west = paper.index("x80y50"), paper.index("x70y60")
    assert paper.branch[node][Heading.WEST] == (south, west, -1)
    assert paper.turn_to(node, Heading.WEST, west) is Turn.FORWARD
    assert paper.turn_to(node, int(Heading.WEST), south) is Turn.LEFT


def test_branch_at_middle_junction_x40y60(paper: Layout) -> None:
    node = paper.index("x40y60")
    north, south, west = paper.index("x40y70"), paper.index("x40y50"), paper.index("x30y60")
    assert paper.branch[node][Heading.WEST] == (south, west, north)


def test_corner_x0y120_arriving_north_only_turns_right(paper: Layout) -> None:
    node = paper.index("x0y120")
    east = paper.index("x10y120")
    assert paper.branch[node][Heading.NORTH] == (-1, -1, east)
    assert paper.turn_to(node, Heading.NORTH, east) is Turn.RIGHT


def test_turn_to_rejects_non_successor_and_u_turn(paper: Layout) -> None:
    node = paper.index("x0y120")
    with pytest.raises(ValueError, match="not a successor"):
        paper.turn_to(node, Heading.NORTH, paper.index("x0y110"))
    # Arriving heading WEST, the only edge (east) would be a U-turn.
    with pytest.raises(ValueError, match="U-turn"):
        paper.turn_to(node, Heading.WEST, paper.index("x10y120"))


def test_every_edge_is_drivable_from_every_arrival(paper: Layout) -> None:
    for (u, v), heading in paper.edge_heading.items():
        for w in paper.successors[v]:
            turn = paper.turn_to(v, heading, w)
            assert paper.branch[v][heading][turn] == w, (u, v, w)


def test_index_unknown_id(paper: Layout) -> None:
    with pytest.raises(LayoutError, match=r"paper-layout\.toml: unknown node id 'x41y110'"):
        paper.index("x41y110")


def test_layout_is_frozen_and_hashable(paper: Layout) -> None:
    with pytest.raises(AttributeError):
        paper.name = "other"  # type: ignore[misc]
    assert hash(paper) == hash(paper)


# --------------------------------------------------------------------------------------------
# A user's own layout file

# A 6-node clockwise loop around a 2 x 1 rectangle:
#   a(0,1) -> b(1,1) -> c(2,1)
#     ^                   |
#   f(0,0) <- e(1,0) <- d(2,0)
SMALL_NODES = """\
nodes = [
  { id = "a", x = 0, y = 1 },
  { id = "b", x = 1, y = 1 },
  { id = "c", x = 2, y = 1 },
  { id = "d", x = 2, y = 0 },
  { id = "e", x = 1, y = 0 },
  { id = "f", x = 0, y = 0 },
]
"""
SMALL_EDGES = """\
edges = [
  ["a", "b"],
  ["b", "c"],
  ["c", "d"],
  ["d", "e"],
  ["e", "f"],
  ["f", "a"],
]
"""
SMALL_STATIONS = """\
[stations]
Load = "a"
Unload = "d"
D1 = "b"
P1 = "e"
"""
SMALL = 'name = "tiny"\n' + SMALL_NODES + SMALL_EDGES + SMALL_STATIONS


def _write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_user_layout_loads_and_routes(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL, "tiny-layout.toml")
    layout = load_layout(path)
    assert layout.name == "tiny"
    assert layout.source == str(path)
    assert layout.n_types == 1
    assert list(layout.stations) == ["Load", "Unload", "D1", "P1"]
    i = layout.index
    assert layout.distance[i("a")][i("f")] == 5
    assert layout.distance[i("e")][i("b")] == 3
    assert layout.path(i("e"), i("b")) == [i("e"), i("f"), i("a"), i("b")]
    assert layout.next_hop[i("c")][i("a")] == i("d")
    # Arriving at c heading EAST, the edge to d turns RIGHT (south).
    assert layout.turn_to(i("c"), Heading.EAST, i("d")) is Turn.RIGHT
    assert layout.branch[i("b")][Heading.EAST] == (-1, i("c"), -1)


def test_user_layout_str_path_and_name_default(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('name = "tiny"\n', ""), "my-plant-layout.toml")
    layout = load_layout(str(path))
    assert layout.name == "my-plant"
    assert layout.units == "m"


# --------------------------------------------------------------------------------------------
# Validation: every error names the file and the node, edge or key at fault


def _assert_error(path: Path, *fragments: str) -> None:
    with pytest.raises(LayoutError, match="^" + re.escape(str(path))) as info:
        load_layout(path)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message


def test_missing_file(tmp_path: Path) -> None:
    _assert_error(tmp_path / "nope.toml", "no such layout file", "paper")


def test_not_a_builtin_name() -> None:
    with pytest.raises(LayoutError, match=r"^papr: no such layout file"):
        load_layout("papr")


def test_invalid_toml(tmp_path: Path) -> None:
    path = _write(tmp_path, 'name = "x"\nnodes = [ { id = "a", x = 0 \n')
    _assert_error(path, "not valid TOML", "line")


def test_unknown_top_level_key(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace("edges = [", "edgse = ["))
    _assert_error(path, "unknown top-level key 'edgse'", "did you mean 'edges'?")


def test_missing_top_level_key(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL_NODES + SMALL_STATIONS)
    _assert_error(path, "missing required key 'edges'")


def test_top_level_wrong_type(tmp_path: Path) -> None:
    path = _write(tmp_path, "name = 3\n" + SMALL_NODES + SMALL_EDGES + SMALL_STATIONS)
    _assert_error(path, "'name' must be a string")


def test_node_missing_coordinate(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('{ id = "c", x = 2, y = 1 }', '{ id = "c", x = 2 }'))
    _assert_error(path, "nodes[2] (id 'c')", "missing key 'y'")


def test_node_missing_id(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('{ id = "c", x = 2, y = 1 }', "{ x = 2, y = 1 }"))
    _assert_error(path, "nodes[2]", "missing key 'id'")


def test_node_extra_key(tmp_path: Path) -> None:
    path = _write(
        tmp_path, SMALL.replace('{ id = "c", x = 2, y = 1 }', '{ id = "c", x = 2, y = 1, z = 0 }')
    )
    _assert_error(path, "nodes[2] (id 'c')", "unknown key 'z'")


def test_node_non_numeric_coordinate(tmp_path: Path) -> None:
    path = _write(
        tmp_path, SMALL.replace('{ id = "c", x = 2, y = 1 }', '{ id = "c", x = "2", y = 1 }')
    )
    _assert_error(path, "id 'c'", "'x' must be a number")


def test_node_boolean_coordinate(tmp_path: Path) -> None:
    path = _write(
        tmp_path, SMALL.replace('{ id = "c", x = 2, y = 1 }', '{ id = "c", x = 2, y = true }')
    )
    _assert_error(path, "id 'c'", "'y' must be a number")


def test_node_non_finite_coordinate(tmp_path: Path) -> None:
    path = _write(
        tmp_path, SMALL.replace('{ id = "c", x = 2, y = 1 }', '{ id = "c", x = inf, y = 1 }')
    )
    _assert_error(path, "id 'c'", "'x' must be finite")


def test_duplicate_node_id(tmp_path: Path) -> None:
    path = _write(
        tmp_path, SMALL.replace('{ id = "e", x = 1, y = 0 }', '{ id = "b", x = 1, y = 0 }')
    )
    _assert_error(path, "duplicate node id 'b'", "nodes[1] and nodes[4]")


def test_two_nodes_same_coordinates(tmp_path: Path) -> None:
    path = _write(
        tmp_path, SMALL.replace('{ id = "e", x = 1, y = 0 }', '{ id = "e", x = 1, y = 1 }')
    )
    _assert_error(path, "'b' and 'e'", "(1, 1)")


def test_edge_not_a_pair(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('["b", "c"],', '["b", "c", "d"],'))
    _assert_error(path, "edges[1]", "pair of node ids")


def test_edge_not_strings(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('["b", "c"],', '["b", 3],'))
    _assert_error(path, "edges[1]", "pair of node ids")


def test_edge_unknown_node(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('["b", "c"],', '["b", "cc"],'))
    _assert_error(path, "edges[1]", "unknown node 'cc'")


def test_edge_self_loop(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('  ["b", "c"],\n', '  ["b", "c"],\n  ["c", "c"],\n'))
    _assert_error(path, "['c', 'c']", "self-loop")


def test_edge_duplicated(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('  ["b", "c"],\n', '  ["b", "c"],\n  ["b", "c"],\n'))
    _assert_error(path, "['b', 'c'] (edges[2])", "duplicated")


def test_node_without_outgoing_edge(tmp_path: Path) -> None:
    extra = SMALL_NODES.replace("]\n", '  { id = "g", x = 3, y = 1 },\n]\n')
    edges = SMALL_EDGES.replace("]\n", '  ["c", "g"],\n]\n')
    path = _write(tmp_path, extra + edges + SMALL_STATIONS)
    _assert_error(path, "node 'g' has no outgoing edge")


def test_node_without_incoming_edge(tmp_path: Path) -> None:
    extra = SMALL_NODES.replace("]\n", '  { id = "g", x = 3, y = 1 },\n]\n')
    edges = SMALL_EDGES.replace("]\n", '  ["g", "c"],\n]\n')
    path = _write(tmp_path, extra + edges + SMALL_STATIONS)
    _assert_error(path, "node 'g' has no incoming edge")


def test_not_strongly_connected(tmp_path: Path) -> None:
    # Two separate 4-node loops: a-b-e-f (left square) and g-h-i-j (far right square).
    nodes = """\
nodes = [
  { id = "a", x = 0, y = 1 },
  { id = "b", x = 1, y = 1 },
  { id = "e", x = 1, y = 0 },
  { id = "f", x = 0, y = 0 },
  { id = "g", x = 5, y = 1 },
  { id = "h", x = 6, y = 1 },
  { id = "i", x = 6, y = 0 },
  { id = "j", x = 5, y = 0 },
]
edges = [
  ["a", "b"], ["b", "e"], ["e", "f"], ["f", "a"],
  ["g", "h"], ["h", "i"], ["i", "j"], ["j", "g"],
]
[stations]
Load = "a"
Unload = "g"
D1 = "b"
P1 = "h"
"""
    path = _write(tmp_path, nodes)
    _assert_error(path, "node 'a' cannot reach 'g'")


def test_missing_load_station(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('Load = "a"\n', ""))
    _assert_error(path, "missing station 'Load'")


def test_missing_unload_station(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('Unload = "d"\n', ""))
    _assert_error(path, "missing station 'Unload'")


def test_missing_pickup_station(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('P1 = "e"\n', ""))
    _assert_error(path, "missing station 'P1'")


def test_missing_middle_machine_station(tmp_path: Path) -> None:
    # D1, P1 and D3, P3 but no D2 / P2.
    path = _write(tmp_path, SMALL.replace('P1 = "e"\n', 'P1 = "e"\nD3 = "c"\nP3 = "f"\n'))
    _assert_error(path, "missing station 'D2'")


def test_no_machine_stations(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('D1 = "b"\n', "").replace('P1 = "e"\n', ""))
    _assert_error(path, "missing station 'D1'")


def test_unknown_station_name(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('P1 = "e"\n', 'P1 = "e"\nQ1 = "f"\n'))
    _assert_error(path, "unknown station 'Q1'")


def test_station_zero_is_unknown(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('P1 = "e"\n', 'P1 = "e"\nD0 = "f"\n'))
    _assert_error(path, "unknown station 'D0'")


def test_station_unknown_node(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('D1 = "b"', 'D1 = "bb"'))
    _assert_error(path, "station 'D1'", "unknown node 'bb'")


def test_two_stations_on_one_node(tmp_path: Path) -> None:
    path = _write(tmp_path, SMALL.replace('P1 = "e"', 'P1 = "b"'))
    _assert_error(path, "'D1' and 'P1'", "node 'b'")


def test_ambiguous_branch(tmp_path: Path) -> None:
    # From b (1,1) two edges both heading east-ish: to c (2,1) and to g (3,1.5).
    nodes = SMALL_NODES.replace("]\n", '  { id = "g", x = 3, y = 1.5 },\n]\n')
    edges = SMALL_EDGES.replace("]\n", '  ["b", "g"],\n  ["g", "d"],\n]\n')
    path = _write(tmp_path, nodes + edges + SMALL_STATIONS)
    _assert_error(path, "ambiguous branch at node 'b'", "'c' and 'g'", "FORWARD")


def test_u_turn_rejected(tmp_path: Path) -> None:
    # A spur b -> g -> b: arriving at g heading north, the edge back to b heads south.
    nodes = SMALL_NODES.replace("]\n", '  { id = "g", x = 1, y = 2 },\n]\n')
    edges = SMALL_EDGES.replace("]\n", '  ["b", "g"],\n  ["g", "b"],\n]\n')
    path = _write(tmp_path, nodes + edges + SMALL_STATIONS)
    _assert_error(path, "U-turn at node 'b'", "arriving from 'g'")


def test_diagonal_edge_rejected(tmp_path: Path) -> None:
    path = _write(
        tmp_path, SMALL.replace('{ id = "d", x = 2, y = 0 }', '{ id = "d", x = 3, y = 0 }')
    )
    _assert_error(path, "edge ['c', 'd']", "diagonal")
