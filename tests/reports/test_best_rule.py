"""The report compares every dispatcher with the scenario's best rule, learners included."""

from __future__ import annotations

import json
from pathlib import Path

from fms_bench.cli import main
from reports.stats import paired_difference


def _throughputs(out: Path, dispatcher: str) -> dict[int, float]:
    found = {}
    for path in (out / "paper-slow" / dispatcher).glob("seed-*/summary.json"):
        summary = json.loads(path.read_text())
        found[int(summary["seed"])] = float(summary["score"])
    return found


def test_the_comparison_has_the_best_rule_column(tmp_path: Path) -> None:
    out = tmp_path / "r"
    argv = ["run", "--scenario", "paper-slow", "--dispatcher", "fcfs", "--dispatcher", "nsf"]
    argv += ["--dispatcher", "single-hrl", "--seeds", "2", "--horizon", "3000", "--quiet"]
    assert main([*argv, "--baseline", "fcfs", "--out", str(out), "--workers", "1"]) == 0
    text = (out / "report.md").read_text()
    assert "Δ score vs best rule nsf-v0 [95% CI]" in text
    rows: dict[str, str] = {}
    for line in text.splitlines():  # the comparison table comes first
        if "-v0 " in line and "%" in line:
            rows.setdefault(line.split(" | ")[0].strip("| ★⚠"), line)
    assert rows["nsf-v0"].rstrip(" |").endswith("(best rule)")
    diff = paired_difference(_throughputs(out, "single-hrl-v0"), _throughputs(out, "nsf-v0"))
    assert f"{diff.mean:+.3f} [{diff.low:+.3f}, {diff.high:+.3f}]" in rows["single-hrl-v0"]
    assert "The best rule is the rule with the best mean score here (nsf-v0)" in text
