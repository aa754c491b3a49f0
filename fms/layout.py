"""Guide-path layouts: loading them from TOML files, and routing on them.

A layout is a directed graph of discrete locations (nodes) joined by one-way guide-path segments
(edges), plus named stations (``Load``, ``Unload``, ``D1``..``Dn``, ``P1``..``Pn``) placed on
nodes. It is data, not code: the paper's plant ships as ``fms/data/paper-layout.toml`` (the
built-in layout ``"paper"``), and a user describes another plant by copying that file and
editing it.

An AGV moves with the relative actions left, forward and right. Each edge has a compass heading
(its direction rounded to the nearest 90 degrees, north = +y); an AGV arriving at a node with
heading ``h`` takes the outgoing edge heading ``h`` by going forward, ``h + 90`` degrees by
turning right and ``h - 90`` degrees by turning left. It cannot make a U-turn.

Invariants that :func:`load_layout` guarantees for every :class:`Layout`:

* the graph is strongly connected, so every routing table entry is defined;
* at every node the outgoing edges have pairwise different compass headings, so each relative
  move names at most one successor;
* no edge pair ``(u, v), (v, w)`` is a U-turn, so every directed path in the graph can be
  driven with left / forward / right moves, and the node-based shortest paths below are
  drivable whatever the heading the AGV arrived with.

This module does not depend on SimPy.
"""

from __future__ import annotations

import difflib
import importlib.resources
import math
import os
import re
import tomllib
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import Any

from user_errors import UserError

__all__ = [
    "Heading",
    "Layout",
    "LayoutError",
    "Turn",
    "builtin_layouts",
    "load_layout",
]

_BUILTIN_PACKAGE = "fms.data"
_BUILTIN_SUFFIX = "-layout.toml"
_TOP_LEVEL_KEYS = ("name", "description", "units", "nodes", "edges", "stations")
_NODE_KEYS = ("id", "x", "y")
# Station names: D<k> / P<k> with k = 1, 2, ... (no leading zero), plus the two warehouse points.
_MACHINE_STATION = re.compile(r"([DP])([1-9][0-9]*)")


class LayoutError(UserError, ValueError):
    """A layout file is missing, unreadable or invalid, or a node id is unknown.

    The message always starts with the path of the layout file and names the node, edge or key
    at fault.
    """


class Heading(IntEnum):
    """Compass heading of an edge, or of an AGV that has just travelled along it."""

    NORTH = 0
    EAST = 1
    SOUTH = 2
    WEST = 3


class Turn(IntEnum):
    """Relative move of an AGV at a node; the value indexes ``Layout.branch[node][heading]``."""

    LEFT = 0
    FORWARD = 1
    RIGHT = 2


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Layout:
    """A validated guide-path layout with precomputed routing tables.

    Nodes are referred to by index (``0 .. len(node_ids) - 1``) everywhere; ``node_ids`` and
    :meth:`index` convert between indices and the ids used in the file. Instances are built by
    :func:`load_layout`, compare by identity and are hashable.

    Attributes:
        name: Short name of the layout (the file's ``name``; the file stem if absent).
        source: Path of the file the layout was loaded from.
        description: Free-text description from the file ("" if absent).
        units: Unit of the coordinates ("m" if absent).
        node_ids: Node id of each node index, in file order.
        xy: Coordinates ``(x, y)`` of each node, y pointing up (north).
        successors: Successor node indices of each node, in ascending index order.
        edge_heading: Compass heading of each directed edge ``(from, to)``.
        stations: Station name (``"Load"``, ``"Unload"``, ``"D1"``.., ``"P1"``..) -> node index.
        n_types: Number of machines (= part types) n, from the stations ``D1..Dn``, ``P1..Pn``.
        distance: ``distance[a][b]`` is the number of moves on a shortest directed path from
            ``a`` to ``b`` (0 when ``a == b``).
        next_hop: ``next_hop[a][b]`` is the first node after ``a`` on a shortest path from ``a``
            to ``b`` (``a`` itself when ``a == b``); among equally short choices the successor
            with the lowest node index.
        branch: ``branch[node][heading]`` is the triple ``(left, forward, right)`` of successor
            node indices reached by each relative move when arriving at ``node`` with compass
            ``heading``; -1 where there is no such branch. Index it with :class:`Turn`.
    """

    name: str
    source: str
    description: str = ""
    units: str = "m"
    node_ids: tuple[str, ...]
    xy: tuple[tuple[float, float], ...]
    successors: tuple[tuple[int, ...], ...]
    edge_heading: dict[tuple[int, int], Heading]
    stations: dict[str, int]
    n_types: int
    distance: tuple[tuple[int, ...], ...]
    next_hop: tuple[tuple[int, ...], ...]
    branch: tuple[tuple[tuple[int, int, int], ...], ...]
    _index: dict[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_index", {nid: i for i, nid in enumerate(self.node_ids)})

    def __repr__(self) -> str:
        return (
            f"Layout(name={self.name!r}, source={self.source!r}, nodes={len(self.node_ids)}, "
            f"edges={len(self.edge_heading)}, n_types={self.n_types})"
        )

    def index(self, node_id: str) -> int:
        """Return the index of the node with the given id.

        Args:
            node_id: A node id as written in the layout file, e.g. ``"x40y110"``.

        Returns:
            The node's index.

        Raises:
            LayoutError: If the layout has no node with that id.
        """
        try:
            return self._index[node_id]
        except KeyError:
            hint = _did_you_mean(node_id, self.node_ids)
            raise LayoutError(f"{self.source}: unknown node id {node_id!r}{hint}") from None

    def turn_to(self, node: int, heading: Heading | int, target: int) -> Turn:
        """Return the relative move that goes from ``node`` to its successor ``target``.

        Args:
            node: Index of the node the AGV is at.
            heading: Compass heading the AGV arrived at ``node`` with.
            target: Index of a successor of ``node``.

        Returns:
            The move (left, forward or right) along the edge ``node -> target``.

        Raises:
            ValueError: If ``target`` is not a successor of ``node``, or the edge to it would be
                a U-turn for an AGV arriving with ``heading``.
        """
        choices = self.branch[node][heading]
        for turn, succ in zip(Turn, choices, strict=True):
            if succ == target:
                return turn
        a, b = self.node_ids[node], self.node_ids[target]
        if target in self.successors[node]:
            raise ValueError(
                f"edge {a!r} -> {b!r} is a U-turn for an AGV arriving at {a!r} "
                f"heading {Heading(heading).name}"
            )
        raise ValueError(f"{b!r} is not a successor of {a!r}")

    def path(self, a: int, b: int) -> list[int]:
        """Return a shortest directed path from ``a`` to ``b``.

        Args:
            a: Index of the start node.
            b: Index of the end node.

        Returns:
            The node indices ``[a, ..., b]`` inclusive, following ``next_hop``; its length is
            ``distance[a][b] + 1``.
        """
        nodes = [a]
        hop = self.next_hop
        while a != b:
            a = hop[a][b]
            nodes.append(a)
        return nodes


def builtin_layouts() -> list[str]:
    """Return the names of the built-in layouts, sorted (e.g. ``["paper"]``)."""
    root = importlib.resources.files(_BUILTIN_PACKAGE)
    return sorted(
        entry.name[: -len(_BUILTIN_SUFFIX)]
        for entry in root.iterdir()
        if entry.is_file() and entry.name.endswith(_BUILTIN_SUFFIX)
    )


def load_layout(source: str | os.PathLike[str]) -> Layout:
    """Load and validate a layout, and compute its routing tables.

    Args:
        source: The name of a built-in layout (see :func:`builtin_layouts`; ``"paper"`` is the
            paper's plant), or the path of a layout TOML file. A plain string that names a
            built-in layout is taken as that layout; anything else is taken as a path.

    Returns:
        The validated layout.

    Raises:
        LayoutError: If the file is missing, is not valid TOML, or breaks a layout rule. The
            message starts with the file path and names the node, edge or key at fault.
    """
    if isinstance(source, str) and source in builtin_layouts():
        resource = importlib.resources.files(_BUILTIN_PACKAGE).joinpath(source + _BUILTIN_SUFFIX)
        where = str(resource)
        try:
            text = resource.read_text(encoding="utf-8")
        except OSError as exc:  # pragma: no cover - a broken installation
            raise LayoutError(f"{where}: cannot read built-in layout: {exc}") from exc
    else:
        where = os.fspath(source)
        path = Path(where)
        if not path.is_file():
            names = ", ".join(repr(n) for n in builtin_layouts())
            raise LayoutError(
                f"{where}: no such layout file (and not a built-in layout; built-ins: {names})"
            )
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise LayoutError(f"{where}: cannot read layout file: {exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LayoutError(f"{where}: not valid TOML: {exc}") from exc
    return _build(data, where)


# --------------------------------------------------------------------------------------------
# Validation and table construction


def _did_you_mean(word: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _heading_of(dx: float, dy: float) -> Heading | None:
    """Compass heading of the vector (dx, dy), y up; None if exactly diagonal (a tie)."""
    if abs(dx) > abs(dy):
        return Heading.EAST if dx > 0 else Heading.WEST
    if abs(dy) > abs(dx):
        return Heading.NORTH if dy > 0 else Heading.SOUTH
    return None


def _text_field(data: Mapping[str, Any], key: str, default: str, where: str) -> str:
    value = data.get(key, default)
    if not isinstance(value, str):
        raise LayoutError(f"{where}: key {key!r} must be a string, got {value!r}")
    return value


def _parse_nodes(raw: Any, where: str) -> tuple[list[str], list[tuple[float, float]]]:
    if not isinstance(raw, list) or not raw:
        raise LayoutError(f"{where}: key 'nodes' must be a non-empty array of tables")
    ids: list[str] = []
    xy: list[tuple[float, float]] = []
    first_at: dict[str, int] = {}
    at_xy: dict[tuple[float, float], str] = {}
    for k, node in enumerate(raw):
        label = f"nodes[{k}]"
        if not isinstance(node, dict):
            raise LayoutError(f"{where}: {label} must be a table {{ id, x, y }}, got {node!r}")
        nid = node.get("id")
        if isinstance(nid, str) and nid:
            label = f"nodes[{k}] (id {nid!r})"
        for key in node:
            if key not in _NODE_KEYS:
                hint = _did_you_mean(key, _NODE_KEYS)
                raise LayoutError(
                    f"{where}: {label}: unknown key {key!r}{hint}; a node has only id, x and y"
                )
        for key in _NODE_KEYS:
            if key not in node:
                raise LayoutError(f"{where}: {label}: missing key {key!r}")
        if not isinstance(nid, str) or not nid:
            raise LayoutError(f"{where}: {label}: 'id' must be a non-empty string, got {nid!r}")
        coords: list[float] = []
        for key in ("x", "y"):
            value = node[key]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise LayoutError(f"{where}: {label}: {key!r} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise LayoutError(f"{where}: {label}: {key!r} must be finite, got {value!r}")
            coords.append(float(value))
        if nid in first_at:
            raise LayoutError(
                f"{where}: duplicate node id {nid!r} (nodes[{first_at[nid]}] and nodes[{k}])"
            )
        point = (coords[0], coords[1])
        if point in at_xy:
            raise LayoutError(
                f"{where}: nodes {at_xy[point]!r} and {nid!r} are both at ({point[0]:g}, "
                f"{point[1]:g})"
            )
        first_at[nid] = k
        at_xy[point] = nid
        ids.append(nid)
        xy.append(point)
    return ids, xy


def _parse_edges(raw: Any, index: Mapping[str, int], where: str) -> list[tuple[int, int]]:
    if not isinstance(raw, list) or not raw:
        raise LayoutError(f"{where}: key 'edges' must be a non-empty array of [from, to] pairs")
    edges: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    for k, edge in enumerate(raw):
        if (
            not isinstance(edge, list)
            or len(edge) != 2
            or not all(isinstance(end, str) for end in edge)
        ):
            raise LayoutError(
                f'{where}: edges[{k}] must be a pair of node ids ["from", "to"], got {edge!r}'
            )
        for end in edge:
            if end not in index:
                hint = _did_you_mean(end, list(index))
                raise LayoutError(
                    f"{where}: edge {edge!r} (edges[{k}]) refers to unknown node {end!r}{hint}"
                )
        a, b = index[edge[0]], index[edge[1]]
        if a == b:
            raise LayoutError(f"{where}: edge {edge!r} (edges[{k}]) is a self-loop")
        if (a, b) in seen:
            raise LayoutError(f"{where}: edge {edge!r} (edges[{k}]) is duplicated")
        seen.add((a, b))
        edges.append((a, b))
    return edges


def _parse_stations(raw: Any, index: Mapping[str, int], where: str) -> tuple[dict[str, int], int]:
    if not isinstance(raw, dict):
        raise LayoutError(f"{where}: 'stations' must be a table of name = \"node id\"")
    numbers: dict[str, set[int]] = {"D": set(), "P": set()}
    stations: dict[str, int] = {}
    holder: dict[int, str] = {}
    for name, nid in raw.items():
        match = _MACHINE_STATION.fullmatch(name)
        if match:
            numbers[match.group(1)].add(int(match.group(2)))
        elif name not in ("Load", "Unload"):
            raise LayoutError(
                f"{where}: unknown station {name!r}; stations are Load, Unload, D1..Dn and P1..Pn"
            )
        if not isinstance(nid, str):
            raise LayoutError(f"{where}: station {name!r} must be a node id string, got {nid!r}")
        if nid not in index:
            hint = _did_you_mean(nid, list(index))
            raise LayoutError(f"{where}: station {name!r} refers to unknown node {nid!r}{hint}")
        node = index[nid]
        if node in holder:
            raise LayoutError(
                f"{where}: stations {holder[node]!r} and {name!r} are both on node {nid!r}"
            )
        holder[node] = name
        stations[name] = node
    for name in ("Load", "Unload"):
        if name not in stations:
            raise LayoutError(f"{where}: missing station {name!r}")
    n_types = max(numbers["D"] | numbers["P"], default=0)
    if n_types == 0:
        raise LayoutError(f"{where}: missing station 'D1' (and 'P1'); at least one machine")
    for k in range(1, n_types + 1):
        for kind in ("D", "P"):
            if k not in numbers[kind]:
                raise LayoutError(
                    f"{where}: missing station '{kind}{k}' (stations D1..D{n_types} and "
                    f"P1..P{n_types} are required)"
                )
    # Canonical order: Load, Unload, D1..Dn, P1..Pn.
    order = ["Load", "Unload"]
    order += [f"D{k}" for k in range(1, n_types + 1)]
    order += [f"P{k}" for k in range(1, n_types + 1)]
    return {name: stations[name] for name in order}, n_types


def _reachable(start: int, adjacency: Sequence[Sequence[int]]) -> list[bool]:
    seen = [False] * len(adjacency)
    seen[start] = True
    queue = deque([start])
    while queue:
        u = queue.popleft()
        for v in adjacency[u]:
            if not seen[v]:
                seen[v] = True
                queue.append(v)
    return seen


def _bfs_distances(start: int, adjacency: Sequence[Sequence[int]]) -> list[int]:
    dist = [-1] * len(adjacency)
    dist[start] = 0
    queue = deque([start])
    while queue:
        u = queue.popleft()
        du = dist[u] + 1
        for v in adjacency[u]:
            if dist[v] < 0:
                dist[v] = du
                queue.append(v)
    return dist


def _build(data: dict[str, Any], where: str) -> Layout:
    for key in data:
        if key not in _TOP_LEVEL_KEYS:
            hint = _did_you_mean(key, _TOP_LEVEL_KEYS)
            allowed = ", ".join(_TOP_LEVEL_KEYS)
            raise LayoutError(
                f"{where}: unknown top-level key {key!r}{hint}; allowed keys: {allowed}"
            )
    for key in ("nodes", "edges", "stations"):
        if key not in data:
            raise LayoutError(f"{where}: missing required key {key!r}")
    name = _text_field(data, "name", Path(where).stem.removesuffix("-layout"), where)
    description = _text_field(data, "description", "", where)
    units = _text_field(data, "units", "m", where)

    ids, xy = _parse_nodes(data["nodes"], where)
    index = {nid: i for i, nid in enumerate(ids)}
    edges = _parse_edges(data["edges"], index, where)
    stations, n_types = _parse_stations(data["stations"], index, where)

    n = len(ids)
    succ: list[list[int]] = [[] for _ in range(n)]
    pred: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges:
        succ[a].append(b)
        pred[b].append(a)
    for v in range(n):
        if not succ[v]:
            raise LayoutError(f"{where}: node {ids[v]!r} has no outgoing edge")
        if not pred[v]:
            raise LayoutError(f"{where}: node {ids[v]!r} has no incoming edge")
        succ[v].sort()
        pred[v].sort()

    edge_heading: dict[tuple[int, int], Heading] = {}
    for a, b in edges:
        heading = _heading_of(xy[b][0] - xy[a][0], xy[b][1] - xy[a][1])
        if heading is None:
            raise LayoutError(
                f"{where}: edge [{ids[a]!r}, {ids[b]!r}] runs exactly diagonally, so its compass "
                "heading is ambiguous; move one of its nodes"
            )
        edge_heading[(a, b)] = heading

    # branch[v][h] = (left, forward, right); relative turn (g - h) % 4 maps 3 -> LEFT,
    # 0 -> FORWARD, 1 -> RIGHT, and 2 (a U-turn) to no branch.
    slot_of = {3: Turn.LEFT, 0: Turn.FORWARD, 1: Turn.RIGHT}
    branch: list[tuple[tuple[int, int, int], ...]] = []
    for v in range(n):
        incoming = sorted({edge_heading[(u, v)] for u in pred[v]})
        per_heading: list[tuple[int, int, int]] = []
        for h in Heading:
            moves = [-1, -1, -1]
            for w in succ[v]:
                turn = slot_of.get((edge_heading[(v, w)] - h) % 4)
                if turn is None:
                    continue
                if moves[turn] >= 0 and h in incoming:
                    raise LayoutError(
                        f"{where}: ambiguous branch at node {ids[v]!r}: edges to "
                        f"{ids[moves[turn]]!r} and {ids[w]!r} are both {turn.name} for an AGV "
                        f"arriving heading {h.name}"
                    )
                if moves[turn] < 0:
                    moves[turn] = w
            per_heading.append((moves[0], moves[1], moves[2]))
        branch.append(tuple(per_heading))

    # No U-turns anywhere, so any directed path is drivable (see the module docstring).
    for v in range(n):
        for u in pred[v]:
            h_in = edge_heading[(u, v)]
            for w in succ[v]:
                if edge_heading[(v, w)] == (h_in + 2) % 4:
                    raise LayoutError(
                        f"{where}: edge [{ids[v]!r}, {ids[w]!r}] is a U-turn at node "
                        f"{ids[v]!r} for an AGV arriving from {ids[u]!r} (AGVs can only turn "
                        "left, go forward or turn right)"
                    )

    forward = _reachable(0, succ)
    for v in range(n):
        if not forward[v]:
            raise LayoutError(f"{where}: node {ids[0]!r} cannot reach {ids[v]!r}")
    backward = _reachable(0, pred)
    for v in range(n):
        if not backward[v]:
            raise LayoutError(f"{where}: node {ids[v]!r} cannot reach {ids[0]!r}")

    # Routing tables: one BFS per source (O(N * E)), then the lowest-index successor that
    # lies on a shortest path (O(N * E)).
    distance = [_bfs_distances(a, succ) for a in range(n)]
    next_hop: list[tuple[int, ...]] = []
    for a in range(n):
        row = [a] * n
        for b in range(n):
            if b != a:
                want = distance[a][b] - 1
                row[b] = next(s for s in succ[a] if distance[s][b] == want)
        next_hop.append(tuple(row))

    return Layout(
        name=name,
        source=where,
        description=description,
        units=units,
        node_ids=tuple(ids),
        xy=tuple(xy),
        successors=tuple(tuple(s) for s in succ),
        edge_heading=edge_heading,
        stations=stations,
        n_types=n_types,
        distance=tuple(tuple(row) for row in distance),
        next_hop=tuple(next_hop),
        branch=tuple(branch),
    )
