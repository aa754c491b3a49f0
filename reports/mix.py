"""The score's names and the served mix: how much of each part type's demand a dispatcher
delivered.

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

SCORE_HEADERS = {
    "throughput": "score: demanded mix /min",
    "flow_time": "score: flow time (s)",
}
"""The comparison table's score column, per ``metrics.score`` (docs/model.md §7.2)."""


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


def served_over_last(timeseries: Any, share: float) -> tuple[list[float], list[int]]:
    """Per part type, its share of its own arrivals delivered over the last ``share`` of a
    run's time-series windows (at least one), and the types underserved there; empty lists
    for a time series without per-type counts (``fms.metrics.timeseries_columns``)."""
    arrived = [c for c in timeseries.columns if c.startswith("arrived_t")]
    if not arrived or len(timeseries) == 0:
        return [], []
    arrived.sort(key=lambda c: int(c.removeprefix("arrived_t")))
    k = max(1, math.ceil(share * len(timeseries)))
    end = timeseries.iloc[-1]
    start = timeseries.iloc[-k - 1] if k < len(timeseries) else None
    shares: list[float] = []
    offered = delivered_total = 0.0
    for column in arrived:
        delivered = "delivered_" + column.removeprefix("arrived_")
        a = float(end[column]) - (float(start[column]) if start is not None else 0.0)
        d = float(end[delivered]) - (float(start[delivered]) if start is not None else 0.0)
        offered += a
        delivered_total += min(d, a)
        shares.append(min(d / a, 1.0) if a > 0 else math.nan)
    overall = delivered_total / offered if offered else 0.0
    under = [
        i + 1 for i, x in enumerate(shares) if not math.isnan(x) and (x < 0.5 * overall or x == 0.0)
    ]
    return shares, under


def shares_cell(shares: Sequence[float], under: Sequence[int]) -> str:
    """Per-type served shares as one cell, with the mark (see ``mix_cell``)."""
    if not shares:
        return "—"
    text = "/".join("—" if math.isnan(x) else f"{100 * x:.0f}" for x in shares) + " %"
    if under:
        text += f" {UNSERVED} " + " ".join(str(t) for t in under)
    return text
