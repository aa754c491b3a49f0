"""``fms-bench reproduce``: the report of a small quick reproduction, resume, user errors."""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import pytest

from fms_bench.cli import main

SMALL = ["reproduce", "--quick", "--seeds", "2", "--workers", "1", "--quiet"]

WAREHOUSE = """
title = "A warehouse: two robots against one"
claim = "Two robots clear the warehouse in fewer steps."
figure = "Figure 99"
testbed = "warehouse"

[[runs]]
scenario = "warehouse-1"
dispatchers = ["coop-hrl", "single-hrl"]

[[tests]]
kind = "lower"
a = "coop-hrl"
b = "single-hrl"
metric = "steps"
"""
"""An experiment on a testbed this installation does not have: listed "not yet runnable"."""


@pytest.fixture(scope="module")
def definitions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("experiments")
    for name in ("rules-no-room-check", "counts-agv", "counts-trash"):
        shipped = files("fms_bench") / "experiments" / f"{name}.toml"
        (folder / f"{name}.toml").write_text(shipped.read_text(encoding="utf-8"), "utf-8")
    (folder / "fig99-warehouse.toml").write_text(WAREHOUSE, encoding="utf-8")
    # Figure 3 on a shorter quick horizon: a few episodes, to keep this test fast.
    fig03 = (files("fms_bench") / "experiments" / "fig03-trash.toml").read_text(encoding="utf-8")
    (folder / "fig03-trash.toml").write_text(f"quick_horizon_s = 6000\n{fig03}", "utf-8")
    return folder


@pytest.fixture(scope="module")
def small(definitions: Path) -> list[str]:
    return [*SMALL, "--experiments", str(definitions)]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory, small: list[str]) -> Path:
    out = tmp_path_factory.mktemp("repro") / "r"
    assert main([*small, "--out", str(out)]) == 0
    return out


def _summary_rows(md: str) -> dict[str, list[str]]:
    start = md.index("### Claims")
    end = md.index("\n## ", start)
    rows = [line for line in md[start:end].splitlines() if line.startswith("| ")][1:]
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in rows]
    return {c[0]: c for c in cells if c and not c[0].startswith("experiment")}


def test_the_report_has_a_verdict_per_claim_and_lists_what_cannot_run(reproduced: Path) -> None:
    assert sorted(p.name for p in reproduced.iterdir()) == [
        "figures",
        "fms-bench.json",
        "reproduction.html",
        "reproduction.json",
        "reproduction.md",
        "runs",
    ]
    assert sorted(p.name for p in (reproduced / "runs").iterdir()) == [
        "default-3000s",
        "default-6000s",
        "no-room-check-3000s",
    ]
    md = (reproduced / "reproduction.md").read_text(encoding="utf-8")
    rows = _summary_rows(md)
    assert sorted(rows) == [
        "counts-agv",
        "counts-trash",
        "fig03-trash",
        "fig99-warehouse",
        "rules-no-room-check",
    ]
    assert rows["fig03-trash"][3].endswith(" (quick)")
    assert rows["fig03-trash"][4].startswith("steps: coop-hrl − single-hrl: ")
    assert "Runs: 2 seeds (1..2, common to every dispatcher), 6000 steps each (quick" in md
    # Figure 3 as the paper draws it: steps per episode against the episode.
    assert (reproduced / "figures" / "fig03-trash-trash-steps.png").stat().st_size > 0
    assert "Figure 3: steps against episode, log scale" in md
    assert rows["fig99-warehouse"][3] == "not yet runnable"
    assert rows["counts-agv"][3] == "contradicted"  # navigation: 400 values, not 100
    assert rows["counts-trash"][3] == "reproduced"
    assert rows["rules-no-room-check"][3] == "inconclusive (quick)"  # NSF, 2 seeds
    # Seeded figures: FCFS locks the shop on both seeds without the room check.
    assert rows["rules-no-room-check"][4] == (
        "fcfs@no-room-check − fcfs: -9.550 [-11.456, -7.644] (n=2); "
        "hqf@no-room-check − hqf: -9.500 [-12.041, -6.959] (n=2); "
        "nsf@no-room-check − nsf: -3.050 [-11.309, +5.209] (n=2)"
    )
    assert "QUICK RUN" in md
    assert (
        "Not yet runnable: the warehouse testbed is not here yet: this installation has plant, "
        "taxi, trash.\n" in md
    )
    assert "Runs it needs: warehouse-1: coop-hrl, single-hrl; 5 seeds, horizon 30000.\n" in md
    assert "fms-bench run --scenario paper --dispatcher fcfs-v0 --dispatcher hqf-v0" in md
    assert "--set check_room=false" in md
    plan = json.loads((reproduced / "reproduction.json").read_text(encoding="utf-8"))
    assert plan["quick"] is True
    assert [e["definition"]["name"] for e in plan["experiments"]] == [
        "counts-agv",
        "counts-trash",
        "fig03-trash",
        "fig99-warehouse",
        "rules-no-room-check",
    ]


def test_resume_runs_nothing_twice(
    reproduced: Path, small: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main([*small, "--out", str(reproduced), "--resume"]) == 0
    assert capsys.readouterr().out.startswith("0 run(s), 20 already complete; reproduction: ")


def test_an_output_holding_a_reproduction_is_refused_without_resume(
    reproduced: Path, small: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main([*small, "--out", str(reproduced)]) == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: --out {reproduced} already holds a reproduction; add --resume to "
        "complete it, or choose another --out\n"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--only", "fig99", "--out", "x"], "fms-bench: error: --only fig99: no such experiment; "),
        ([], "fms-bench: error: reproduce needs --out DIR\n"),
        (
            ["--experiments", "defs", "--out", "x"],
            "fms-bench: error: --experiments defs: No such file or directory\n",
        ),
    ],
)
def test_user_errors_exit_2_in_one_line(
    args: list[str],
    message: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_the_quick_reproduction_decides_every_experiment(tmp_path: Path) -> None:
    # What CI runs (.ci/run): every experiment reduced, a few minutes on 2 cores.
    out = tmp_path / "quick"
    assert main(["reproduce", "--quick", "--quiet", "--out", str(out)]) == 0
    rows = _summary_rows((out / "reproduction.md").read_text(encoding="utf-8"))
    plan = json.loads((out / "reproduction.json").read_text(encoding="utf-8"))
    assert len(rows) == len(plan["experiments"]) == 14
    decided = ("reproduced", "contradicted", "inconclusive")
    for entry in plan["experiments"]:
        name = entry["definition"]["name"]
        assert entry["runnable"], name
        if entry["counts"]:  # counts are exact, not reduced
            assert rows[name][3] in decided, name
        else:
            assert rows[name][3] in [f"{v} (quick)" for v in decided], name
    assert (rows["counts-taxi"][3], rows["counts-trash"][3]) == ("contradicted", "reproduced")
