"""The counts that docs/model.md section 9 states, checked against the learners' own code.

A change to an abstraction in ``learners/agv.py`` fails here until the document says the new
count, so the document and the code cannot drift apart silently.
"""

from __future__ import annotations

import itertools
from pathlib import Path

from testkit import idle_plant as _plant

from fms.plant import Plant
from learners.agv import AgvGraph, build_graph, state_layout
from learners.maxq import Team

DOC = Path(__file__).resolve().parents[2] / "docs" / "model.md"

def doc_table(heading: str) -> list[list[str]]:
    """The body rows (cells) of the table under ``### heading`` in docs/model.md."""
    text = DOC.read_text(encoding="utf-8")
    start = text.index(f"\n### {heading}")
    end = text.find("\n##", start + 1)
    lines = [line for line in text[start:end].splitlines() if line.startswith("|")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[2:]]


def _count(text: str) -> int:
    return int(text.replace(",", ""))


def _root_keys(plant: Plant, agv: AgvGraph, pos: int) -> int:
    """Distinct keys of C(Root, s, child at pos) over every combination of type-1 variables."""
    n = plant.n_types
    root = agv.graph.subtasks[agv.root]
    f = state_layout(n)
    keys = set()
    for loc, heading, status, d, p, w in itertools.product(
        range(len(plant.layout.node_ids)),
        range(4),
        range(2 * n + 1),
        range(plant.input_capacity + 1),
        range(plant.output_capacity + 1),
        (0, 1),
    ):
        state = [0] * (f["event"] + 1)
        state[f["loc"]], state[f["heading"]], state[f["status"]] = loc, heading, status
        state[f["d"]], state[f["p"]], state[f["w"]] = d, p, w
        keys.add(root.key(tuple(state), pos))
    return len(keys)


def test_section_9_3_abstraction_counts_are_the_codes() -> None:
    plant = _plant()
    n = plant.n_types
    agv = build_graph(plant, cooperative_root=False, cooperative_nav=False)
    tasks = agv.graph.subtasks

    def size(names: list[str]) -> int:
        sizes = {tasks[agv.graph.index(name)].key_size for name in names}
        assert len(sizes) == 1, f"{names} have different key sizes {sizes}"
        return sizes.pop()

    code = {
        "C(Root, s, DMi)": _root_keys(plant, agv, 0),
        "C(Root, s, DAi)": _root_keys(plant, agv, n),
        "C(Root, s, idle)": _root_keys(plant, agv, 2 * n),
        "C(DMi, s, child)": size([f"DM{i}" for i in range(1, n + 1)]),
        "C(DAi, s, child)": size([f"DA{i}" for i in range(1, n + 1)]),
        "C(Nav, s, move), each of the ten": size(list(agv.nav)),
        "V(load-i, s)": size([f"load-{i}" for i in range(1, n + 1)]),
        "V(unload, s)": size(["unload"]),
        "V(left / forward / right / idle, s)": size(["left", "forward", "right", "idle"]),
    }
    assert len(agv.nav) == 10
    doc = {row[0]: _count(row[-1]) for row in doc_table("9.3")}
    assert doc == code, "update docs/model.md section 9.3 to the code's abstractions"


def test_section_9_4_joint_context_counts_are_the_codes() -> None:
    plant = _plant()
    code: dict[tuple[str, str], int] = {}
    for joint in ("same-task", "full"):
        agv = build_graph(plant, cooperative_root=True, cooperative_nav=True, joint=joint)
        team = Team(agv.graph, plant.n_agvs)
        code["Root", f"`{joint}`"] = team.context_size(agv.root)
        nav_sizes = {team.context_size(task) for task in agv.nav.values()}
        assert len(nav_sizes) == 1
        code["a navigation subtask", f"`{joint}`"] = nav_sizes.pop()
    doc = {(row[0], row[1]): _count(row[-1]) for row in doc_table("9.4")}
    assert doc == code, "update docs/model.md section 9.4 to the code's joint contexts"


def test_section_9_5_flat_state_counts_follow_from_the_layout() -> None:
    code: dict[str, int] = {}
    for name in ("paper", "paper-cap1"):
        plant = _plant(name)
        n = plant.n_types
        # The (location, heading) pairs an AGV can be in: one per heading it can arrive with.
        pairs = {(b, int(h)) for (_, b), h in plant.layout.edge_heading.items()}
        assert len(pairs) == 104
        levels = (plant.input_capacity + 1) ** n * (plant.output_capacity + 1) ** n
        code[name] = len(pairs) * (2 * n + 1) * levels * 2**n
    doc = {row[0].split(" ")[0].strip("`"): _count(row[-1]) for row in doc_table("9.5")}
    assert doc == code, "update docs/model.md section 9.5"
