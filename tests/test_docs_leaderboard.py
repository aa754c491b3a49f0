"""The leaderboard in the docs is what ``fms-bench suite`` writes from the committed results:
its overall table in ``docs/reports.md``, and ``docs/leaderboard/leaderboard.md`` in full."""

from __future__ import annotations

from pathlib import Path

from reports.leaderboard import leaderboard_markdown, read_runs_csv, summary_markdown

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- leaderboard: begin"
END = "<!-- leaderboard: end -->"


def _page_table() -> str:
    text = (ROOT / "docs" / "reports.md").read_text(encoding="utf-8")
    start = text.index("\n", text.index(BEGIN)) + 1
    return text[start : text.index(END)]


def test_the_pages_table_is_the_tools_output_from_the_committed_runs() -> None:
    rows = read_runs_csv(ROOT / "docs" / "leaderboard" / "leaderboard-runs.csv")
    assert _page_table() == summary_markdown(rows)
    written = (ROOT / "docs" / "leaderboard" / "leaderboard.md").read_text(encoding="utf-8")
    assert written == leaderboard_markdown(rows)


def test_the_committed_runs_cover_every_suite_scenario() -> None:
    from fms.scenario import suite_scenarios

    rows = read_runs_csv(ROOT / "docs" / "leaderboard" / "leaderboard-runs.csv")
    assert {row["scenario"] for row in rows} == set(suite_scenarios())


def test_the_deep_baselines_leaderboard_is_the_tools_output_from_its_committed_runs() -> None:
    """docs/leaderboard-deep/: the suite with the deep-RL baselines (docs/fleet-dispatch.md),
    three training seeds each, on every suite scenario."""
    from fms.scenario import suite_scenarios

    folder = ROOT / "docs" / "leaderboard-deep"
    rows = read_runs_csv(folder / "leaderboard-runs.csv")
    written = (folder / "leaderboard.md").read_text(encoding="utf-8")
    assert written == leaderboard_markdown(rows)
    assert {row["scenario"] for row in rows} == set(suite_scenarios())
    for baseline in ("ppo-v0", "ppo-rule-v0"):
        seeds = {row["seed"] for row in rows if row["dispatcher"] == baseline}
        assert len(seeds) >= 3, (baseline, seeds)
