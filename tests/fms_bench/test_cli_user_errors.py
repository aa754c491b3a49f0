"""The sharp edges of issue 12: a user's mistake is one line on stderr and exit 2, before any run.

Each test is a mistake a new user made on a plant of their own (``user_plant``: 3 machines,
34 locations) or with a hostile input.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from fms_bench.cli import main


def _one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run the CLI; it must exit 2 with one line on stderr, no traceback; return the line."""
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("fms-bench: error: ")
    return lines[0].removeprefix("fms-bench: error: ")


def _run(scenario: Path, out: Path) -> list[str]:
    return [
        "run",
        "--scenario",
        str(scenario),
        "--dispatcher",
        "nsf",
        "--horizon",
        "300",
        "--out",
        str(out),
        "--quiet",
        "--no-report",
    ]


def test_a_start_node_not_in_the_layout_exits_2_naming_the_users_key(
    user_plant: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = user_plant.write_scenario(
        "bad-start.toml", 'extends = "user-plant.toml"\n[agvs]\nstart = ["x0y10", "x0y11"]\n'
    )
    line = _one_line_exit_2(_run(bad, tmp_path / "o"), capsys)
    assert line == (
        f"{bad}: agvs.start[1] is 'x0y11', which is not a node of layout 'user-ring' "
        f"({user_plant.layout.resolve()}); did you mean 'x0y10'?"
    )
    assert not (tmp_path / "o").exists()  # before any run


def test_a_start_node_not_in_the_paper_layout_blames_the_key_not_the_builtin_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "typo.toml"
    bad.write_text(
        'extends = "paper"\n[agvs]\nstart = ["x100y60", "x100y70", "x100y80", "x10y90"]\n'
    )
    line = _one_line_exit_2(_run(bad, tmp_path / "o"), capsys)
    assert line.startswith(
        f"{bad}: agvs.start[3] is 'x10y90', which is not a node of layout 'paper'"
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[arrivals]\npart_mix = [0.5, 0.5]\n[machines]\nassembly_mean_s = [20.0, 20.0]\n",
            "arrivals.part_mix has 2 part types but layout 'user-ring'",
        ),
        (
            "[arrivals]\npart_mix = [0.25, 0.25, 0.25, 0.25]\n"
            "[machines]\nassembly_mean_s = [20.0, 20.0, 20.0, 20.0]\n",
            "arrivals.part_mix has 4 part types but layout 'user-ring'",
        ),
        ("[agvs]\ncount = 35\n", "agvs.count = 35 AGVs do not fit on the 34 locations"),
    ],
)
def test_a_scenario_that_does_not_fit_its_layout_exits_2_before_any_run(
    user_plant: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    bad = user_plant.write_scenario("misfit.toml", f'extends = "user-plant.toml"\n{text}')
    line = _one_line_exit_2(_run(bad, tmp_path / "o"), capsys)
    assert line.startswith(f"{bad}: {message}")
    assert not (tmp_path / "o").exists()


def test_an_inherited_start_exits_2_saying_where_it_came_from(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    three = tmp_path / "three.toml"
    three.write_text('extends = "paper"\nname = "three"\n[agvs]\ncount = 3\n')
    line = _one_line_exit_2(_run(three, tmp_path / "o"), capsys)
    assert "agvs.start is not set in this scenario: its value comes from " in line
    assert line.endswith("paper.toml")


def test_another_layout_without_starts_runs_from_the_layouts_default_starts(
    user_plant: Any, tmp_path: Path
) -> None:
    ring = user_plant.write_scenario(
        "ring.toml",
        'extends = "paper"\nname = "ring"\nlayout = "user-layout.toml"\n'
        "[arrivals]\npart_mix = [0.3, 0.3, 0.4]\n"
        "[machines]\nassembly_mean_s = [20.0, 20.0, 20.0]\n",
    )
    assert main(_run(ring, tmp_path / "o")) == 0
    written = (tmp_path / "o" / "ring" / "nsf-v0" / "seed-1" / "scenario.toml").read_text()
    assert "start = []" in written
