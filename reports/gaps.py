"""The suite table: each rule's score per scenario, and the gap between the best and the worst.

``python -m reports.gaps DIR`` reads ``DIR/results.csv`` (a sweep of several dispatchers over
common seeds) and prints, per scenario, every dispatcher's mean score with its 95 %
t-interval over seeds, then the best and the worst by the scenario's score (its direction
from ``fms.metrics.HIGHER_IS_BETTER``), their relative gap, and the paired interval of the
worst's difference from the best over the seeds both ran (common random numbers). The table
is markdown, as docs/model.md §10.3 shows it.
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from fms.metrics import HIGHER_IS_BETTER
from reports import ReportError
from reports.stats import Interval, paired_difference, t_interval


@dataclass(frozen=True)
class Gap:
    """The best and the worst dispatcher of one scenario by its score.

    Attributes:
        scenario: the scenario's name.
        score_name: its ``metrics.score``.
        scores: per dispatcher, its mean score with its interval over seeds.
        best: the best dispatcher.
        worst: the worst dispatcher.
        relative: |worst - best| / |best|, the gap as a share of the best's mean score.
        paired: worst minus best, per seed, with its interval.
    """

    scenario: str
    score_name: str
    scores: dict[str, Interval]
    best: str
    worst: str
    relative: float
    paired: Interval


def read_scores(results: Path) -> dict[str, tuple[str, dict[str, dict[int, float]]]]:
    """Per scenario, its score name and per dispatcher its score by seed (finished runs)."""
    if not results.is_file():
        raise ReportError(f"no results.csv in {results.parent}")
    out: dict[str, tuple[str, dict[str, dict[int, float]]]] = {}
    with results.open(newline="") as handle:
        for row in csv.DictReader(handle):
            if row["status"] != "ok" or not row.get("score"):
                continue
            _, per = out.setdefault(row["scenario"], (row["score_name"], {}))
            per.setdefault(row["dispatcher"], {})[int(row["seed"])] = float(row["score"])
    return out


def gaps(results: Path) -> list[Gap]:
    """The :class:`Gap` of every scenario in ``results`` (a ``results.csv``)."""
    found = []
    for scenario, (score_name, per) in read_scores(results).items():
        higher = HIGHER_IS_BETTER[score_name]
        scores = {d: t_interval([v for _, v in sorted(by.items())]) for d, by in per.items()}
        ranked = sorted(scores, key=lambda d: scores[d].mean, reverse=higher)
        best, worst = ranked[0], ranked[-1]
        relative = abs(scores[worst].mean - scores[best].mean) / abs(scores[best].mean)
        paired = paired_difference(per[worst], per[best])
        found.append(Gap(scenario, score_name, scores, best, worst, relative, paired))
    return found


def _fmt(interval: Interval, digits: int) -> str:
    return f"{interval.mean:.{digits}f} ± {interval.half_width:.{digits}f}"


def markdown(found: Sequence[Gap]) -> str:
    """The suite table: a row per scenario, a column per dispatcher, then the gap."""
    dispatchers = sorted({d for gap in found for d in gap.scores})
    head = ["scenario", "score", *dispatchers, "best", "worst", "gap", "worst - best (paired)"]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    for gap in found:
        digits = 3 if gap.score_name == "throughput" else 0
        unit = "/min, higher better" if gap.score_name == "throughput" else " s, lower better"
        cells = [
            f"`{gap.scenario}`",
            gap.score_name + unit,
            *(_fmt(gap.scores[d], digits) if d in gap.scores else "" for d in dispatchers),
            gap.best,
            gap.worst,
            f"{gap.relative:.0%}",
            f"{_fmt(gap.paired, digits)} (n = {gap.paired.n})",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Print the suite table of the sweep in ``argv[0]``; exit 2 on a folder without runs."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m reports.gaps DIR   (DIR holds a sweep's results.csv)")
        return 2
    try:
        print(markdown(gaps(Path(args[0]) / "results.csv")), end="")
    except ReportError as err:
        print(f"reports.gaps: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
