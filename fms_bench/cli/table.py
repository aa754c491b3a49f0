"""The table a sweep prints: one line per run, its score, throughput and wall time."""

from __future__ import annotations

import math
from typing import Any


def format_score(row: dict[str, Any]) -> str:
    """The run's score with its unit: the demanded mix per minute, or flow time."""
    score = row.get("score")
    if not isinstance(score, int | float) or math.isnan(score):
        return ""
    if row.get("score_name") == "flow_time":
        return f"{score:.0f} s flow"
    return f"{score:.3f}/min"


def format_table(rows: list[dict[str, Any]]) -> str:
    """The runs' rows as aligned columns; a failed run says so, another testbed's run shows
    its own headline measure."""
    header = (
        "scenario",
        "dispatcher",
        "seed",
        "score",
        "unserved",
        "thr/min",
        "ceiling",
        "share",
        "delivered",
        "wall s",
    )
    lines: list[tuple[str, ...]] = [header]
    for row in rows:
        if row["status"] != "ok":
            lines.append(
                (row["scenario"], row["dispatcher"], str(row["seed"]), "failed", *[""] * 6)
            )
            continue
        if row["throughput_per_min"] is None:
            # Another testbed: its own headline measure is its score (the plant's columns,
            # per minute and against the plant's ceiling, mean nothing there).
            score = f"{row['headline_value']:.3f} ({row['headline']})"
            lines.append(
                (
                    row["scenario"],
                    row["dispatcher"],
                    str(row["seed"]),
                    score,
                    *[""] * 5,
                    f"{row['wall_s']:.2f}",
                )
            )
            continue
        lines.append(
            (
                row["scenario"],
                row["dispatcher"],
                str(row["seed"]),
                format_score(row),
                f"⚠ {row['underserved_types']}" if row.get("underserved_types") else "",
                f"{row['throughput_per_min']:.3f}",
                f"{row['bound_per_min']:.3f}",
                f"{row['share_of_bound']:.1%}",
                str(row["assemblies_delivered"]),
                f"{row['wall_s']:.2f}",
            )
        )
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(line, widths, strict=True)) for line in lines
    )
