"""``fms-bench reproduce``: the report of a small quick reproduction, resume, user errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fms_bench.cli import main

SMALL = [
    "reproduce",
    "--only",
    "rules-no-room-check",
    "--only",
    "counts-agv",
    "--only",
    "fig03-trash",
    "--quick",
    "--seeds",
    "2",
    "--workers",
    "1",
    "--quiet",
]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("repro") / "r"
    assert main([*SMALL, "--out", str(out)]) == 0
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
        "reproduction.html",
        "reproduction.json",
        "reproduction.md",
        "runs",
    ]
    assert sorted(p.name for p in (reproduced / "runs").iterdir()) == [
        "default-3000s",
        "no-room-check-3000s",
    ]
    md = (reproduced / "reproduction.md").read_text(encoding="utf-8")
    rows = _summary_rows(md)
    assert sorted(rows) == ["counts-agv", "fig03-trash", "rules-no-room-check"]
    assert rows["fig03-trash"][3] == "not yet runnable"
    assert rows["counts-agv"][3] == "contradicted"  # navigation: 400 values, not 100
    assert rows["rules-no-room-check"][3] == "inconclusive (quick)"  # NSF, 2 seeds
    # Seeded figures: FCFS locks the shop on both seeds without the room check.
    assert rows["rules-no-room-check"][4] == (
        "fcfs@no-room-check − fcfs: -9.550 [-11.456, -7.644] (n=2); "
        "hqf@no-room-check − hqf: -9.500 [-12.041, -6.959] (n=2); "
        "nsf@no-room-check − nsf: -3.050 [-11.309, +5.209] (n=2)"
    )
    assert "QUICK RUN" in md
    assert "Not yet runnable: the trash testbed is not here yet" in md
    assert "fms-bench run --scenario paper --dispatcher fcfs-v0 --dispatcher hqf-v0" in md
    assert "--set check_room=false" in md
    plan = json.loads((reproduced / "reproduction.json").read_text(encoding="utf-8"))
    assert plan["quick"] is True
    assert [e["definition"]["name"] for e in plan["experiments"]] == [
        "counts-agv",
        "fig03-trash",
        "rules-no-room-check",
    ]


def test_resume_runs_nothing_twice(reproduced: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main([*SMALL, "--out", str(reproduced), "--resume"]) == 0
    assert capsys.readouterr().out.startswith("0 run(s), 16 already complete; reproduction: ")


def test_an_output_holding_a_reproduction_is_refused_without_resume(
    reproduced: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main([*SMALL, "--out", str(reproduced)]) == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: --out {reproduced} already holds a reproduction; add --resume to "
        "complete it, or choose another --out\n"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--only", "fig99", "--out", "x"], "fms-bench: error: --only fig99: no such experiment; "),
        ([], "fms-bench: error: reproduce needs --out DIR\n"),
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
def test_the_quick_reproduction_decides_every_agv_experiment(tmp_path: Path) -> None:
    # What CI runs (.ci/run): every experiment reduced, a few minutes on 2 cores.
    out = tmp_path / "quick"
    assert main(["reproduce", "--quick", "--quiet", "--out", str(out)]) == 0
    rows = _summary_rows((out / "reproduction.md").read_text(encoding="utf-8"))
    plan = json.loads((out / "reproduction.json").read_text(encoding="utf-8"))
    for entry in plan["experiments"]:
        name = entry["definition"]["name"]
        if entry["definition"]["testbed"] == "agv":
            assert rows[name][3] != "not yet runnable", name
        else:
            assert rows[name][3] in (
                "not yet runnable",
                "reproduced (quick)",
                "contradicted (quick)",
                "inconclusive (quick)",
            ), name
