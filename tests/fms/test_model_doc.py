"""The plant figures that docs/model.md states, checked against the model's code.

The stations, the distance table, the ceiling's legs and its reproduction snippet, and the
defaults of the decisions table are read from the document and compared with what the code
computes, so the document cannot drift from the model silently.
"""

from __future__ import annotations

import contextlib
import io
import re
import tomllib
from pathlib import Path

import pytest

from fms.layout import Layout
from fms.metrics import ceiling
from fms.scenario import Scenario, load_scenario, scenario_to_dict

DOC = Path(__file__).resolve().parents[2] / "docs" / "model.md"


def section(heading: str) -> str:
    """The text under ``### heading`` (or ``## heading``) of docs/model.md, to the next one."""
    text = DOC.read_text(encoding="utf-8")
    match = re.search(rf"^##+ {re.escape(heading)}.*$", text, flags=re.MULTILINE)
    assert match, f"docs/model.md has no section {heading!r}"
    end = text.find("\n##", match.end())
    return text[match.end() : end if end >= 0 else len(text)]


def table(heading: str) -> list[list[str]]:
    """The body rows (cells) of every table in a section, header and rule lines left out."""
    rows: list[list[str]] = []
    in_table = 0
    for line in section(heading).splitlines():
        in_table = in_table + 1 if line.startswith("|") else 0
        if in_table > 2:  # line 1 of a table is its header, line 2 the rule under it
            rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows



def test_section_2_3_stations_are_the_layouts(layout: Layout) -> None:
    doc = {}
    for row in table("2.3"):
        names = [name.strip() for name in row[0].split(",")]
        nodes = re.findall(r"`([^`]+)`", row[1])
        assert len(names) == len(nodes), row
        doc.update(zip(names, nodes, strict=True))
    code = {name: layout.node_ids[node] for name, node in layout.stations.items()}
    assert doc == code


def test_section_2_5_distance_table_is_the_layouts(layout: Layout) -> None:
    rows = table("2.5")
    names = [row[0] for row in rows]
    assert names == [
        "Load",
        "Unload",
        *(f"D{i}" for i in range(1, 5)),
        *(f"P{i}" for i in range(1, 5)),
    ]
    s, d = layout.stations, layout.distance
    for row in rows:
        assert [int(x) for x in row[1:]] == [d[s[row[0]]][s[b]] for b in names], row[0]


def test_section_8_3_legs_are_the_ceilings(layout: Layout) -> None:
    rows = table("8.3")
    assert [row[0] for row in rows] == ["1", "2", "3", "4"]
    s, d = layout.stations, layout.distance
    pickups = [s["Load"]] + [s[f"P{i}"] for i in range(1, 5)]
    fast = ceiling(load_scenario("paper"), layout).fleet_seconds
    slow = ceiling(load_scenario("paper-slow"), layout).fleet_seconds
    for row in rows:
        i = int(row[0])
        drop, pick = s[f"D{i}"], s[f"P{i}"]
        legs = [
            d[s["Load"]][drop],
            min(d[drop][p] for p in pickups),
            d[pick][s["Unload"]],
            min(d[s["Unload"]][p] for p in pickups),
        ]
        assert [int(x) for x in row[1:5]] == legs
        assert int(row[5]) == sum(legs) + 4
        assert float(row[6].removesuffix(" s")) == pytest.approx(fast[i - 1])
        assert float(row[7].removesuffix(" s")) == pytest.approx(slow[i - 1])


def test_section_8_6_snippet_prints_what_the_document_says() -> None:
    text = section("8.6")
    code = re.search(r"```python\n(.*?)```", text, flags=re.DOTALL)
    printed = re.search(r"```text\n(.*?)```", text, flags=re.DOTALL)
    assert code and printed
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code.group(1), "docs/model.md section 8.6", "exec"), {})
    assert out.getvalue() == printed.group(1)


def test_section_11_lists_every_scenario_key_with_its_default() -> None:
    defaults = scenario_to_dict(Scenario())
    stated = {}
    for row in table("11."):
        match = re.fullmatch(r"`(\w+)\.(\w+) = (.+)`", row[-1])
        if match is not None:  # the other tables there hold layout and code decisions
            table_name, key, value = match.groups()
            stated[f"{table_name}.{key}"] = tomllib.loads(f"v = {value}")["v"]
    code = {
        f"{name}.{key}": value
        for name, keys in defaults.items()
        if isinstance(keys, dict)
        for key, value in keys.items()
    }
    assert stated == code, "docs/model.md section 11 must list every scenario key and default"


# "docs/model.md section 6" in the code and the README; "[`model.md`](model.md) section 6" in
# the pages beside it.
CITATION = re.compile(r"model\.md[`),\s]*(?:§|section )(\d+(?:\.\d+)?)")


def test_every_citation_of_the_document_names_one_of_its_sections() -> None:
    root = DOC.parents[1]
    headings = set(re.findall(r"^##+ (\d+(?:\.\d+)?)\.? ", DOC.read_text(encoding="utf-8"), re.M))
    pages = [path for path in (root / "docs").glob("*.md") if path != DOC]
    files = [root / "README.md", *pages] + [
        path
        for package in ("fms", "dispatchers", "learners", "fms_bench", "reports", "examples")
        for path in (root / package).rglob("*")
        if path.suffix in (".py", ".toml", ".md")
    ]
    cited = {}
    for path in files:
        for number in CITATION.findall(path.read_text(encoding="utf-8")):
            cited.setdefault(number, path.relative_to(root).as_posix())
    assert cited, "the code cites docs/model.md sections"
    missing = {number: where for number, where in cited.items() if number not in headings}
    assert not missing, f"citations of docs/model.md sections that do not exist: {missing}"
