"""The report's document model and its two writers: tables, figures and sections, written as
one self-contained HTML page and as Markdown with linked figure files.

Every report of the project (the run report, the evaluation sections, the reproduction
report) is built from these objects; the cell formatters here give every table the same
number style, and the path helpers keep paths of the machine a report was made on out of it.
"""

from __future__ import annotations

import base64
import html
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from reports.stats import Interval


@dataclass
class Table:
    """A table for both outputs: a header and rows of cells (already formatted)."""

    header: list[str]
    rows: list[list[str]]
    note: str = ""


@dataclass
class Figure:
    """A figure written to ``figures/``: its file and what it shows.

    ``more`` is a second view of the same data, shown on request: folded away under
    ``more_label`` in the HTML page (a ``<details>`` element, no script), linked in Markdown.
    """

    path: Path
    caption: str
    more: Figure | None = None
    more_label: str = ""


@dataclass
class Section:
    """One scenario's part of the report."""

    title: str
    intro: list[str] = field(default_factory=list)
    tables: list[tuple[str, Table]] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)


@dataclass
class Report:
    """Everything the two outputs show."""

    title: str
    header: list[str]
    failures: Table | None
    sections: list[Section]
    provenance: list[tuple[str, Table]]
    scenario_toml: dict[str, str]


def shown_path(path: str | Path, root: Path) -> str:
    """``path`` as the report shows it: relative to the report's folder ``root`` if it lies
    inside it (``"."`` for the folder itself), else by its name alone.

    So no report carries a path of the machine it was made on, and a report still reads
    right when its folder is moved, mailed or committed.
    """
    target = Path(path).resolve()
    try:
        return target.relative_to(root.resolve()).as_posix() or "."
    except ValueError:
        return target.name or str(path)


def shown_argument(argument: str, root: Path) -> str:
    """A command-line argument with an absolute path in it (``/x/y`` or ``--opt=/x/y``)
    shown by :func:`shown_path`; other arguments as they are."""
    option, equals, value = argument.partition("=")
    if equals and option.startswith("-") and Path(value).is_absolute():
        return f"{option}={shown_path(value, root)}"
    return shown_path(argument, root) if Path(argument).is_absolute() else argument


QUOTED_PATH = re.compile(r'"([^"\n]+)"')


def shown_toml(text: str, root: Path) -> str:
    """A scenario file with every absolute path in a string (the ``layout``, made absolute
    when the scenario was loaded) shown by :func:`shown_path`."""

    def shorten(match: re.Match[str]) -> str:
        value = match.group(1)
        return f'"{shown_path(value, root)}"' if Path(value).is_absolute() else match.group(0)

    return QUOTED_PATH.sub(shorten, text)


def format_number(value: float, digits: int = 3) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def format_interval(interval: Interval, digits: int = 3, signed: bool = False) -> str:
    if interval.n == 0:
        return "—"
    sign = "+" if signed else ""
    mean = f"{interval.mean:{sign}.{digits}f}"
    if math.isnan(interval.low):
        return mean
    return f"{mean} [{interval.low:{sign}.{digits}f}, {interval.high:{sign}.{digits}f}]"


def format_share(value: float) -> str:
    return "—" if math.isnan(value) else f"{value:.1%}"


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "scenario"


# --- output -------------------------------------------------------------------------------

CSS = """
body { font-family: Georgia, 'Times New Roman', serif; max-width: 64em; margin: 2em auto;
       padding: 0 1em; color: #111; line-height: 1.4; }
h1, h2, h3 { font-family: Helvetica, Arial, sans-serif; }
h2 { border-bottom: 1px solid #999; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: .8em 0; font-size: .9em; display: block;
        overflow-x: auto; max-width: 100%; }
th, td { border: 1px solid #bbb; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #eee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
p.note { font-size: .85em; color: #444; margin-top: -.4em; }
figure { margin: 1.2em 0; page-break-inside: avoid; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .85em; color: #333; }
details { margin: -.6em 0 1.2em; }
summary { cursor: pointer; font-size: .85em; color: #1f4e79; }
pre { background: #f6f6f6; border: 1px solid #ddd; padding: .6em; font-size: .8em;
      overflow-x: auto; }
.failed { background: #fdecea; border: 1px solid #e0a39c; padding: .5em 1em; }
@media print { body { max-width: none; } h2 { page-break-before: auto; } }
"""

_NUMERIC = re.compile(r"^[+\-−]?[\d.,]+(%| \[.*\])?( \*)?$")


def _html_table(table: Table) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in table.header)
    body = []
    for row in table.rows:
        cells = []
        for cell in row:
            cls = ' class="num"' if _NUMERIC.match(cell) else ""
            cells.append(f"<td{cls}>{html.escape(cell)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    show_head = any(table.header)
    out = "<table>" + (f"<thead><tr>{head}</tr></thead>" if show_head else "")
    out += "<tbody>" + "".join(body) + "</tbody></table>"
    if table.note:
        out += f'<p class="note">{html.escape(table.note)}</p>'
    return out


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _md_table(table: Table) -> str:
    header = [_md_cell(h) or " " for h in table.header]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in table.rows]
    if table.note:
        lines += ["", f"*{table.note}*"]
    return "\n".join(lines)


def _data_uri(path: Path) -> str:
    mime = "image/gif" if path.suffix == ".gif" else "image/png"
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _html_figure(figure: Figure) -> str:
    return (
        f'<figure><img alt="{html.escape(figure.path.stem)}" '
        f'src="{_data_uri(figure.path)}"><figcaption>{html.escape(figure.caption)}'
        "</figcaption></figure>"
    )


def to_html(report: Report) -> str:
    """The self-contained HTML page."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(report.title)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>{html.escape(report.title)}</h1>",
    ]
    parts += [f"<p>{html.escape(line)}</p>" for line in report.header]
    if report.failures is not None:
        parts.append('<div class="failed"><h3>Failed runs</h3>')
        parts.append(_html_table(report.failures) + "</div>")
    for section in report.sections:
        parts.append(f"<h2>{html.escape(section.title)}</h2>")
        parts += [f"<p>{html.escape(line)}</p>" for line in section.intro]
        for name, table in section.tables:
            parts.append(f"<h3>{html.escape(name)}</h3>{_html_table(table)}")
        for figure in section.figures:
            parts.append(_html_figure(figure))
            if figure.more is not None:
                parts.append(
                    f"<details><summary>{html.escape(figure.more_label)}</summary>"
                    f"{_html_figure(figure.more)}</details>"
                )
    parts.append("<h2>Provenance</h2>")
    for name, table in report.provenance:
        parts.append(f"<h3>{html.escape(name)}</h3>{_html_table(table)}")
    for scenario, text in report.scenario_toml.items():
        parts.append(f"<h3>Scenario file: {html.escape(scenario)}</h3>")
        parts.append(f"<pre>{html.escape(text)}</pre>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def to_markdown(report: Report, root: Path) -> str:
    """The Markdown version, linking to the figure files relative to ``root``."""
    parts = [f"# {report.title}", ""]
    parts += [line + "\n" for line in report.header]
    if report.failures is not None:
        parts += ["## Failed runs", "", _md_table(report.failures), ""]
    for section in report.sections:
        parts += [f"## {section.title}", ""]
        parts += [line + "\n" for line in section.intro]
        for name, table in section.tables:
            parts += [f"### {name}", "", _md_table(table), ""]
        for figure in section.figures:
            rel = figure.path.relative_to(root).as_posix()
            parts += [f"![{figure.path.stem}]({rel})", "", f"*{figure.caption}*", ""]
            if figure.more is not None:
                more = figure.more.path.relative_to(root).as_posix()
                parts += [f"{figure.more_label}: [{more}]({more})", ""]
    parts += ["## Provenance", ""]
    for name, table in report.provenance:
        parts += [f"### {name}", "", _md_table(table), ""]
    for scenario, text in report.scenario_toml.items():
        parts += [f"### Scenario file: {scenario}", "", "```toml", text.rstrip(), "```", ""]
    return "\n".join(parts)
