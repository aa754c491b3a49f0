"""The leaderboard: per scenario, every dispatcher's score with its interval, its share of
the scenario's bound and its rank; then one normalised score per dispatcher over the suite.

It reads one flat table, one row per run (``LEADERBOARD_COLUMNS``), which ``fms-bench suite``
writes as ``leaderboard-runs.csv`` beside ``leaderboard.md``; the overall table in
docs/reports.md is ``summary_markdown`` of the committed ``docs/leaderboard/leaderboard-runs.csv``,
and ``docs/leaderboard/leaderboard.md`` its ``leaderboard_markdown``.

Definitions (docs/model.md section 13):

- score: the scenario's declared score (``metrics.score``): the demanded mix delivered per
  minute (higher is better; docs/model.md section 7.2) or flow time in seconds (lower is
  better), mean over seeds with its 95% Student-t interval;
- share of bound: throughput / ceiling, or flow-time bound / flow time, so that 100 % is the
  bound either way;
- rank: 1 for the best mean; equal means share a rank;
- served mix: each part type's share of its own arrivals delivered, mean over seeds, and
  ``reports.mix.UNSERVED`` on a dispatcher that left a type underserved on some seed;
- Δ vs best rule: the paired difference from the best rule of that scenario (the best
  dispatcher of family ``rule``) over the seeds both ran (common random numbers);
- normalised score: (score - random's score) / (bound - random's score) on each scenario,
  0 for the random rule ``random-v0`` and 1 for the bound, averaged over the scenarios
  (none on a scenario where the random rule comes within 1 % of the bound: nothing to tell
  apart there).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reports.mix import UNSERVED, mean_served_shares, underserved_types
from reports.stats import Interval, paired_difference, t_interval

LEADERBOARD_COLUMNS = (
    "scenario",
    "dispatcher",
    "family",
    "seed",
    "status",
    "score_name",
    "higher_is_better",
    "score",
    "bound",
    "error",
    "served_share_by_type",
    "underserved_types",
)
"""Columns of ``leaderboard-runs.csv``: one row per evaluated run (``served_share_by_type``:
each part type's share of its own arrivals delivered, space-separated, type 1 first;
``underserved_types``: the types served below half the overall share, space-separated)."""

RANDOM_RULE = "random-v0"
"""The rule that scores 0 on the normalised scale."""

BEST_RULE_MARK = "★"
"""Marks the best rule of a scenario."""

MIN_SPAN = 0.01
"""A scenario's normalised scale needs the random rule at least this share of the bound
away from the bound."""

SCORE_LABELS = {"throughput": "throughput per min", "flow_time": "flow time s"}


@dataclass(frozen=True)
class Entry:
    """One dispatcher on one scenario.

    Attributes:
        dispatcher: its id.
        family: ``rule``, ``learner`` or ``plugin``.
        score: mean score over its seeds, with the interval.
        per_seed: seed -> score.
        served: per part type, the mean served share over its seeds (empty if unknown).
        underserved: the part types it left underserved on some seed.
        share: its share of the bound (nan without a bound).
        rank: 1 for the best.
        normalised: its normalised score (nan without random's runs or a bound).
    """

    dispatcher: str
    family: str
    score: Interval
    per_seed: Mapping[int, float]
    served: tuple[float, ...]
    underserved: tuple[int, ...]
    share: float
    rank: int
    normalised: float


@dataclass(frozen=True)
class ScenarioBoard:
    """The leaderboard of one scenario.

    Attributes:
        scenario: its name.
        score_name: ``throughput`` or ``flow_time``.
        higher_is_better: the score's direction.
        bound: the scenario's bound on the score (nan if unknown).
        entries: ranked, best first.
        best_rule: the best rule's id, or None when no rule ran.
        not_ranked: dispatcher id -> why (its runs failed, e.g. a scenario it refuses).
    """

    scenario: str
    score_name: str
    higher_is_better: bool
    bound: float
    entries: list[Entry]
    best_rule: str | None
    not_ranked: dict[str, str]


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _truth(value: Any) -> bool:
    return str(value).strip().lower() in ("true", "1")


def write_runs_csv(rows: Iterable[Mapping[str, Any]], path: Path) -> None:
    """Write ``rows`` (``LEADERBOARD_COLUMNS``) as CSV; floats keep every digit (repr)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(LEADERBOARD_COLUMNS)
    for row in rows:
        writer.writerow(["" if row.get(c) is None else row.get(c) for c in LEADERBOARD_COLUMNS])
    path.write_text(buffer.getvalue(), encoding="utf-8")


def read_runs_csv(path: Path) -> list[dict[str, Any]]:
    """The rows of a ``leaderboard-runs.csv``."""
    with path.open(encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def _numbers(cell: Any) -> list[float]:
    """A space-separated cell of ``leaderboard-runs.csv`` (or a list) as floats."""
    if isinstance(cell, list | tuple):
        return [_float(x) for x in cell]
    return [_float(x) for x in str(cell or "").split()]


def _rank(means: list[float], higher_is_better: bool) -> list[int]:
    """Competition ranks (1, 1, 3) of ``means``; equal means share a rank."""
    sign = -1.0 if higher_is_better else 1.0
    keys = [sign * m for m in means]
    return [1 + sum(other < key for other in keys) for key in keys]


def scenario_boards(rows: Sequence[Mapping[str, Any]]) -> list[ScenarioBoard]:
    """The boards of every scenario in ``rows``, in the order the scenarios first appear."""
    by_scenario: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        by_scenario.setdefault(str(row["scenario"]), []).append(row)
    boards = []
    for scenario, runs in by_scenario.items():
        ok = [r for r in runs if r["status"] == "ok" and not math.isnan(_float(r["score"]))]
        first = ok[0] if ok else runs[0]
        higher = _truth(first["higher_is_better"])
        bounds = [_float(r["bound"]) for r in ok]
        bound = bounds[0] if bounds else math.nan
        per_dispatcher: dict[str, dict[int, float]] = {}
        families: dict[str, str] = {}
        mixes: dict[str, list[dict[str, Any]]] = {}
        for r in ok:
            per_dispatcher.setdefault(str(r["dispatcher"]), {})[int(r["seed"])] = _float(r["score"])
            families[str(r["dispatcher"])] = str(r["family"])
            mixes.setdefault(str(r["dispatcher"]), []).append(
                {
                    "served_share_by_type": _numbers(r.get("served_share_by_type")),
                    "underserved_types": [int(t) for t in _numbers(r.get("underserved_types"))],
                }
            )
        not_ranked: dict[str, str] = {}
        for r in runs:
            d = str(r["dispatcher"])
            if d not in per_dispatcher and d not in not_ranked:
                failed = [x for x in runs if x["dispatcher"] == r["dispatcher"]]
                if r["status"] == "refused":
                    not_ranked[d] = f"refuses this scenario: {r['error']}"
                else:
                    not_ranked[d] = f"{len(failed)} run(s) failed: {r['error'] or 'no score'}"
        ids = list(per_dispatcher)
        intervals = [t_interval([v for _, v in sorted(per_dispatcher[d].items())]) for d in ids]
        ranks = _rank([iv.mean for iv in intervals], higher)
        random = per_dispatcher.get(RANDOM_RULE)
        random_mean = t_interval(list(random.values())).mean if random else math.nan
        entries = []
        for d, iv, rank in zip(ids, intervals, ranks, strict=True):
            if math.isnan(bound) or iv.mean <= 0:
                share = math.nan
            else:
                share = iv.mean / bound if higher else bound / iv.mean
            span = bound - random_mean
            # Where the random rule is within MIN_SPAN of the bound, the scale would blow
            # sampling noise up: that scenario gets no normalised score.
            usable = not math.isnan(span) and abs(span) > MIN_SPAN * abs(bound)
            normalised = (iv.mean - random_mean) / span if usable else math.nan
            entries.append(
                Entry(
                    dispatcher=d,
                    family=families[d],
                    score=iv,
                    per_seed=per_dispatcher[d],
                    served=tuple(mean_served_shares(mixes[d])),
                    underserved=tuple(underserved_types(mixes[d])),
                    share=share,
                    rank=rank,
                    normalised=normalised,
                )
            )
        entries.sort(key=lambda e: (e.rank, e.dispatcher))
        rules = [e for e in entries if e.family == "rule"]
        boards.append(
            ScenarioBoard(
                scenario=scenario,
                score_name=str(first["score_name"]),
                higher_is_better=higher,
                bound=bound,
                entries=entries,
                best_rule=rules[0].dispatcher if rules else None,
                not_ranked=not_ranked,
            )
        )
    return boards


def _num(value: float, digits: int) -> str:
    # + 0.0 turns -0.0 (random's own score on a lower-is-better scale) into 0.0.
    return "-" if math.isnan(value) else f"{value + 0.0:.{digits}f}"


def _interval(iv: Interval, digits: int, signed: bool = False) -> str:
    sign = "+" if signed else ""
    mean = "-" if math.isnan(iv.mean) else f"{iv.mean:{sign}.{digits}f}"
    if math.isnan(iv.low):
        return mean
    return f"{mean} [{iv.low:{sign}.{digits}f}, {iv.high:{sign}.{digits}f}]"


def _table(header: Sequence[str], lines: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(line) + " |" for line in lines]
    return out


def _name(entry: Entry, best_rule: str | None) -> str:
    mark = f" {BEST_RULE_MARK}" if entry.dispatcher == best_rule else ""
    family = "" if entry.family == "rule" else f" ({entry.family})"
    unserved = f" {UNSERVED}" if entry.underserved else ""
    return f"`{entry.dispatcher}`{mark}{family}{unserved}"


def _mix(entry: Entry) -> str:
    if not entry.served:
        return "-"
    text = "/".join("-" if math.isnan(x) else f"{100 * x:.0f}" for x in entry.served) + " %"
    if entry.underserved:
        text += f" {UNSERVED} " + " ".join(str(t) for t in entry.underserved)
    return text


def scenario_markdown(board: ScenarioBoard) -> list[str]:
    """One scenario's table, with a heading line and the dispatchers not ranked."""
    digits = 3 if board.score_name == "throughput" else 1
    direction = "higher is better" if board.higher_is_better else "lower is better"
    label = SCORE_LABELS.get(board.score_name, board.score_name)
    lines = [
        f"**{board.scenario}**: {label}, {direction}; bound {_num(board.bound, digits)}",
        "",
    ]
    best = next((e for e in board.entries if e.dispatcher == board.best_rule), None)
    rows = []
    for e in board.entries:
        if best is None:
            delta = "-"
        elif e is best:
            delta = "(best rule)"
        else:
            delta = _interval(paired_difference(e.per_seed, best.per_seed), digits, signed=True)
        share = "-" if math.isnan(e.share) else f"{e.share:.1%}"
        rows.append(
            [
                str(e.rank),
                _name(e, board.best_rule),
                _interval(e.score, digits),
                share,
                _mix(e),
                delta,
                str(e.score.n),
            ]
        )
    lines += _table(
        [
            "rank",
            "dispatcher",
            "score [95% CI]",
            "share of bound",
            "served mix",
            "Δ vs best rule [95% CI]",
            "seeds",
        ],
        rows,
    )
    for d, why in board.not_ranked.items():
        lines += ["", f"Not ranked: `{d}`: {why}"]
    return lines


def overall_markdown(boards: Sequence[ScenarioBoard]) -> list[str]:
    """The normalised score per dispatcher, mean over the scenarios, ranked."""
    names = [b.scenario for b in boards]
    values: dict[str, dict[str, float]] = {}
    families: dict[str, str] = {}
    unserved: dict[str, list[str]] = {}
    for board in boards:
        for e in board.entries:
            values.setdefault(e.dispatcher, {})[board.scenario] = e.normalised
            families[e.dispatcher] = e.family
            if e.underserved:
                unserved.setdefault(e.dispatcher, []).append(board.scenario)
    means = {}
    for d, per in values.items():
        known = [v for v in per.values() if not math.isnan(v)]
        means[d] = math.fsum(known) / len(known) if known else math.nan
    ranked = sorted(
        values,
        key=lambda d: (math.isnan(means[d]), -means[d] if not math.isnan(means[d]) else 0.0, d),
    )
    finite = [means[d] for d in ranked if not math.isnan(means[d])]
    ranks = _rank(finite, True) + [0] * (len(ranked) - len(finite))
    rows = []
    for d, rank in zip(ranked, ranks, strict=True):
        per = values[d]
        count = sum(not math.isnan(per.get(s, math.nan)) for s in names)
        note = "" if count == len(names) else f" ({count} of {len(names)})"
        family = "" if families[d] == "rule" else f" ({families[d]})"
        marked = set(unserved.get(d, []))
        rows.append(
            [
                str(rank) if rank else "-",
                f"`{d}`{family}" + (f" {UNSERVED}" if marked else ""),
                _num(means[d], 3) + note,
                *(
                    _num(per.get(s, math.nan), 3) + (f" {UNSERVED}" if s in marked else "")
                    for s in names
                ),
            ]
        )
    return _table(["rank", "dispatcher", "normalised score", *names], rows)


def summary_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The overall table alone, with its one-line legend (the table in docs/reports.md)."""
    boards = scenario_boards(rows)
    lines = [
        "Normalised score: 0 = the random rule, 1 = the bound, mean over the scenarios "
        f"({len(boards)}); per scenario, the normalised score there. {UNSERVED}: leaves a "
        "part type underserved there (its share of the deliveries below half its share of "
        "the demand) on some seed.",
        "",
        *overall_markdown(boards),
    ]
    return "\n".join(lines) + "\n"


def leaderboard_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The whole leaderboard as Markdown: the overall table, then one table per scenario."""
    lines = [summary_markdown(rows).rstrip("\n")]
    lines += [
        "",
        f"{BEST_RULE_MARK}: the best rule of the scenario, which every other dispatcher is "
        "compared with (Δ: paired over common seeds).",
    ]
    for board in scenario_boards(rows):
        lines += ["", *scenario_markdown(board)]
    return "\n".join(lines) + "\n"
