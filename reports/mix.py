"""The served mix: how much of each part type's demand a dispatcher delivered.

A plant scored by throughput credits only the demanded mix (docs/model.md section 7.2), so a
dispatcher that abandons part types scores low; these helpers show why, in every table that
ranks dispatchers: each type's share of its own arrivals delivered in the measured window
(``served_share_by_type`` of ``summary.json``) and a mark on a dispatcher that leaves a type
underserved (``underserved_types``: below half the overall served share).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

UNSERVED = "⚠"
"""Marks a dispatcher that left a part type underserved on at least one seed."""

UNSERVED_NOTE = (
    f"{UNSERVED} leaves part types underserved (their share of the deliveries below half "
    "their share of the demand) on some seed; the served mix is each type's share of its "
    "own arrivals delivered in the measured window, mean over seeds, type 1 first."
)
"""The note under a table that shows the served mix."""


def mean_served_shares(records: Iterable[Mapping[str, Any]]) -> list[float]:
    """Per part type, the mean of ``served_share_by_type`` over the runs that have it."""
    columns: list[list[float]] = []
    for record in records:
        shares = record.get("served_share_by_type")
        if not isinstance(shares, list):
            continue
        for i, share in enumerate(shares):
            while len(columns) <= i:
                columns.append([])
            if isinstance(share, int | float) and not math.isnan(share):
                columns[i].append(float(share))
    return [sum(c) / len(c) if c else math.nan for c in columns]


def underserved_types(records: Iterable[Mapping[str, Any]]) -> list[int]:
    """The part types (numbered from 1) underserved on any of the runs."""
    found: set[int] = set()
    for record in records:
        types = record.get("underserved_types")
        if isinstance(types, list):
            found.update(int(t) for t in types)
    return sorted(found)


def mix_cell(records: Sequence[Mapping[str, Any]]) -> str:
    """The served mix as one table cell: ``"99/98/97/99 %"``, with the mark and the types a
    dispatcher leaves underserved (``"0/0/0/93 % ⚠ 1 2 3"``); ``"—"`` without per-type
    figures (another testbed, or runs written before they were recorded)."""
    shares = mean_served_shares(records)
    if not shares:
        return "—"
    text = "/".join("—" if math.isnan(x) else f"{100 * x:.0f}" for x in shares) + " %"
    missing = underserved_types(records)
    if missing:
        text += f" {UNSERVED} " + " ".join(str(t) for t in missing)
    return text


def unserved_mark(records: Sequence[Mapping[str, Any]]) -> str:
    """``" ⚠"`` after a dispatcher's name if it left a type underserved, else ``""``."""
    return f" {UNSERVED}" if underserved_types(records) else ""
