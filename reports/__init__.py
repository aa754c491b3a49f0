"""reports: tables and pictures made from run files, never from live objects.

``build_report(dirs, out=...)`` reads the run directories a sweep wrote (``summary.json``,
``timeseries.csv``, ``scenario.toml``, ``provenance.json``, ``error.json``) and writes
``report.html`` (one self-contained file), ``report.md`` and ``figures/*.png``. So a report
can be rebuilt at any time, and runs from several sweeps combined.

The plant drawing is ``fms.drawing.draw_plant`` (the environments' ``render()`` uses it
too); it needs only ``fms.layout`` and matplotlib. Importing this package does not import pandas.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from user_errors import UserError

__all__ = ["ReportError", "build_report"]


class ReportError(UserError):
    """The report cannot be built from what the user pointed at (no runs, unknown baseline)."""


def build_report(dirs: Sequence[Path], *, out: Path, baseline: str | None = None) -> Path:
    """Build the report from the run files under ``dirs``; return the path of report.html.

    Args:
        dirs: sweep output directories; every run directory below them is read.
        out: the folder for ``report.html``, ``report.md`` and ``figures/``.
        baseline: dispatcher name or id the others are compared with, pairwise over their
            common seeds (default: nsf if present, else the first dispatcher).

    Raises:
        ReportError: no run files under ``dirs``, or ``baseline`` names no dispatcher in them.
    """
    from reports.build import write_report

    return write_report(dirs, out=out, baseline=baseline)
