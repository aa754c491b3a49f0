"""A command writes only files it owns: what a folder's record says fms-bench wrote.

Anything else a command would replace (a copy of a committed report or leaderboard, a file of
the user's at an output path) is refused in one line, exit 2, before any run, with nothing on
disk changed; ``--overwrite`` allows it. A folder another command made is refused whatever the
options, and ``evaluate`` never writes into its training folder.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from testkit import one_line_exit_2

from fms_bench.cli import main
from fms_bench.ownership import RECORD

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE_REPORT = ROOT / "docs" / "example-report"
LEADERBOARD = ROOT / "docs" / "leaderboard"
REPRODUCTION = ROOT / "docs" / "reproduction"

QUIET = ["--quiet", "--workers", "1"]
RUN = ["run", "--scenario", "paper-slow", "--dispatcher", "nsf", "--horizon", "400", *QUIET]
LEARN = ["run", "--scenario", "paper-slow", "--dispatcher", "coop-hrl", "--horizon", "400"]
TRAIN = ["train", "--scenario", "paper-slow", "--dispatcher", "coop-hrl", "--horizon", "400"]
SUITE = ["suite", "--scenario", "paper-slow", "--dispatcher", "nsf", "--seeds", "1"]
SUITE += ["--horizon", "400", *QUIET]
REPRODUCE = ["reproduce", "--quick", "--only", "rules-no-room-check", "--seeds", "1", *QUIET]


def checksums(*roots: Path) -> dict[str, str]:
    """Every file and folder under ``roots``: a file by its sha256, a folder as ``dir``."""
    sums = {}
    for root in roots:
        for path in sorted([root, *root.rglob("*")]) if root.exists() else []:
            key = str(path)
            if path.is_dir():
                sums[key] = "dir"
            else:
                sums[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return sums


@dataclass(frozen=True)
class Made:
    """Folders made once for the module: a traced run with its report, and a train sweep."""

    run: Path
    train: Path

    @property
    def run_dir(self) -> Path:
        return self.run / "paper-slow" / "nsf-v0" / "seed-1"


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> Made:
    root = tmp_path_factory.mktemp("made")
    assert main([*RUN, "--trace", "--out", str(root / "run")]) == 0
    assert main([*TRAIN, *QUIET, "--no-report", "--out", str(root / "train")]) == 0
    return Made(run=root / "run", train=root / "train")


def _write(path: Path, text: str = "mine\n") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def refused(
    argv: list[str], capsys: pytest.CaptureFixture[str], *watched: Path
) -> tuple[str, dict[str, str]]:
    """Run ``argv``: exit 2, one line on stderr, no traceback, nothing under ``watched``
    changed; return the line and the checksums."""
    before = checksums(*watched)
    line = one_line_exit_2(argv, capsys)
    assert checksums(*watched) == before
    return line, before


def test_suite_refuses_a_leaderboard_it_did_not_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s"
    shutil.copytree(LEADERBOARD, out)  # a copy of the committed leaderboard
    line, _ = refused([*SUITE, "--out", str(out)], capsys, tmp_path)
    assert line == (
        f"{out / 'leaderboard.md'} (and 1 more) exists and fms-bench did not write it; add "
        "--overwrite to replace it, or choose another --out"
    )
    (out / "leaderboard.md").unlink()
    line, _ = refused([*SUITE, "--out", str(out)], capsys, tmp_path)
    assert line.startswith(f"{out / 'leaderboard-runs.csv'} exists and fms-bench did not")


def test_run_refuses_a_report_it_did_not_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(EXAMPLE_REPORT, copy)
    line, _ = refused([*RUN, "--out", str(copy)], capsys, tmp_path)
    assert line.startswith(f"{copy / 'report.html'} (and ")
    assert line.endswith("add --overwrite to replace it, or choose another --out")
    mine = tmp_path / "mine"
    _write(mine / "report.md", "# my notes\n")
    line, _ = refused([*RUN, "--out", str(mine)], capsys, tmp_path)
    assert line.startswith(f"{mine / 'report.md'} exists and fms-bench did not write it")


def test_save_policy_refuses_a_file_of_the_users(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = _write(tmp_path / "mine.gif", "GIF89a")
    argv = [*LEARN, *QUIET, "--save-policy", str(mine), "--out", str(tmp_path / "o")]
    line, _ = refused(argv, capsys, tmp_path)
    assert line == (
        f"{mine} exists and fms-bench did not write it; add --overwrite to replace it, "
        "or name another --save-policy"
    )
    assert not (tmp_path / "o").exists()  # before any run


def test_evaluate_never_writes_into_its_training_folder(
    made: Made, capsys: pytest.CaptureFixture[str]
) -> None:
    for extra in ([], ["--resume"], ["--resume", "--overwrite"]):
        line, _ = refused(
            ["evaluate", str(made.train), "--out", str(made.train), *QUIET, *extra],
            capsys,
            made.train,
        )
        assert line == (
            f"--out {made.train} is the training folder {made.train}: the held-out runs go "
            f"beside the training runs, never among them; choose another --out (default: "
            f"{made.train}/eval)"
        )


Case = Callable[[Path, Made], list[str]]
"""A command line, given a fresh folder and the module's folders, with what it sets up."""


def _run_into_users_report(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / "report.md")
    return [*RUN, "--out", str(tmp / "o")]


def _run_into_example_report(tmp: Path, made: Made) -> list[str]:
    shutil.copytree(EXAMPLE_REPORT, tmp / "o")
    return [*RUN, "--out", str(tmp / "o")]


def _run_into_users_figure(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / "figures" / "mine.png")
    return [*RUN, "--out", str(tmp / "o")]


def _run_into_a_foreign_record(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / RECORD, "{}\n")
    return [*RUN, "--no-report", "--out", str(tmp / "o")]


def _run_onto_a_users_run_file(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / "paper-slow" / "nsf-v0" / "seed-1" / "scenario.toml")
    return [*RUN, "--no-report", "--out", str(tmp / "o")]


def _run_saving_onto_a_users_file(tmp: Path, made: Made) -> list[str]:
    mine = _write(tmp / "mine.gif")
    return [*LEARN, *QUIET, "--save-policy", str(mine), "--out", str(tmp / "o")]


def _run_resuming_a_train_folder(tmp: Path, made: Made) -> list[str]:
    return [*LEARN, *QUIET, "--resume", "--overwrite", "--out", str(made.train)]


def _train_into_users_report(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / "report.html")
    return [*TRAIN, *QUIET, "--out", str(tmp / "o")]


def _evaluate_into_users_protocol(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / "protocol.json", "{}\n")
    return ["evaluate", str(made.train), "--rule", "nsf", *QUIET, "--out", str(tmp / "o")]


def _evaluate_into_example_report(tmp: Path, made: Made) -> list[str]:
    shutil.copytree(EXAMPLE_REPORT, tmp / "o")
    return ["evaluate", str(made.train), "--rule", "nsf", *QUIET, "--out", str(tmp / "o")]


def _evaluate_into_its_training_folder(tmp: Path, made: Made) -> list[str]:
    return ["evaluate", str(made.train), *QUIET, "--resume", "--out", str(made.train)]


def _evaluate_into_a_run_folder(tmp: Path, made: Made) -> list[str]:
    return ["evaluate", str(made.train), *QUIET, "--resume", "--out", str(made.run)]


def _suite_into_leaderboard_copy(tmp: Path, made: Made) -> list[str]:
    shutil.copytree(LEADERBOARD, tmp / "o")
    return [*SUITE, "--out", str(tmp / "o")]


def _suite_onto_users_leaderboard_runs(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / "leaderboard-runs.csv")
    return [*SUITE, "--out", str(tmp / "o")]


def _suite_onto_users_eval_report(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / "eval" / "report.md")
    return [*SUITE, "--out", str(tmp / "o")]


def _suite_into_a_run_folder(tmp: Path, made: Made) -> list[str]:
    return [*SUITE, "--resume", "--out", str(made.run)]


def _report_into_example_report(tmp: Path, made: Made) -> list[str]:
    shutil.copytree(EXAMPLE_REPORT, tmp / "o")
    return ["report", str(made.run), "--out", str(tmp / "o")]


def _report_into_a_folder_without_record(tmp: Path, made: Made) -> list[str]:
    # Runs fms-bench wrote, copied without the folder's record, beside a report of the user's.
    shutil.copytree(made.run / "paper-slow", tmp / "o" / "paper-slow")
    _write(tmp / "o" / "report.md")
    return ["report", str(tmp / "o")]


def _reproduce_resuming_a_copy(tmp: Path, made: Made) -> list[str]:
    shutil.copytree(REPRODUCTION, tmp / "o")  # the committed reproduction
    return [*REPRODUCE, "--resume", "--out", str(tmp / "o")]


def _reproduce_onto_users_report(tmp: Path, made: Made) -> list[str]:
    _write(tmp / "o" / "reproduction.md")
    return [*REPRODUCE, "--out", str(tmp / "o")]


def _reproduce_into_a_run_folder(tmp: Path, made: Made) -> list[str]:
    return [*REPRODUCE, "--resume", "--out", str(made.run)]


def _animate_onto_users_gif(tmp: Path, made: Made) -> list[str]:
    mine = _write(tmp / "mine.gif", "GIF89a")
    return ["animate", str(made.run_dir), "--end", "4", "--out", str(mine)]


CASES: dict[str, tuple[Case, str]] = {
    "run: a report.md of the user's": (_run_into_users_report, "o/report.md exists"),
    "run: a copy of docs/example-report": (_run_into_example_report, "o/report.html (and "),
    "run: a figure of the user's": (_run_into_users_figure, "o/figures/mine.png exists"),
    "run: a fms-bench.json that is no record": (_run_into_a_foreign_record, "o/fms-bench.json"),
    "run: a user's file at a run's path": (_run_onto_a_users_run_file, "seed-1/scenario.toml"),
    "run --save-policy: a file of the user's": (_run_saving_onto_a_users_file, "mine.gif exists"),
    "run --resume: a train folder": (_run_resuming_a_train_folder, "made by fms-bench train"),
    "train: a report.html of the user's": (_train_into_users_report, "o/report.html exists"),
    "evaluate: a protocol.json of the user's": (_evaluate_into_users_protocol, "protocol.json"),
    "evaluate: a copy of docs/example-report": (_evaluate_into_example_report, "report.html"),
    "evaluate: its training folder": (_evaluate_into_its_training_folder, "training folder"),
    "evaluate --resume: a run folder": (_evaluate_into_a_run_folder, "made by fms-bench run"),
    "suite: a copy of docs/leaderboard": (_suite_into_leaderboard_copy, "o/leaderboard.md (and"),
    "suite: a leaderboard-runs.csv of the user's": (
        _suite_onto_users_leaderboard_runs,
        "o/leaderboard-runs.csv exists",
    ),
    "suite: an eval/report.md of the user's": (_suite_onto_users_eval_report, "eval/report.md"),
    "suite --resume: a run folder": (_suite_into_a_run_folder, "made by fms-bench run"),
    "report --out: a copy of docs/example-report": (_report_into_example_report, "report.html"),
    "report: a folder whose record is lost": (_report_into_a_folder_without_record, "report.md"),
    "reproduce --resume: a copy of docs/reproduction": (
        _reproduce_resuming_a_copy,
        "o/reproduction.json (and ",
    ),
    "reproduce: a reproduction.md of the user's": (_reproduce_onto_users_report, "o/reproduction"),
    "reproduce --resume: a run folder": (_reproduce_into_a_run_folder, "made by fms-bench run"),
    "animate --out: a GIF of the user's": (_animate_onto_users_gif, "mine.gif exists"),
}
"""Every command that writes, with a folder or file it does not own, and a piece of its line."""

ALWAYS = ("made by fms-bench", "training folder")
"""Refusals no option lifts: another command's folder, the training folder."""


@pytest.mark.parametrize("case", list(CASES))
def test_every_command_refuses_what_it_does_not_own(
    case: str, made: Made, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    setup, expected = CASES[case]
    argv = setup(tmp_path, made)
    line, _ = refused(argv, capsys, tmp_path, made.run, made.train)
    assert expected in line, line
    if any(always in expected for always in ALWAYS):
        assert "--overwrite" not in line
    else:
        assert "exists and fms-bench did not write it; add --overwrite to replace it" in line


def test_overwrite_allows_the_replacement_and_claims_the_files(
    made: Made, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(EXAMPLE_REPORT, copy)
    committed = (copy / "report.md").read_text()
    assert main([*RUN, "--overwrite", "--out", str(copy)]) == 0
    assert (copy / "report.md").read_text() != committed
    record = json.loads((copy / RECORD).read_text())
    assert record["made_by"] == "run"
    assert {"results.csv", "report.md", "report.html", "figures/"} <= set(record["files"])
    # Its own now: resuming rewrites the report without --overwrite.
    assert main([*RUN, "--resume", "--out", str(copy)]) == 0

    mine = _write(tmp_path / "mine.gif", "GIF89a")
    argv = [*LEARN, *QUIET, "--save-policy", str(mine), "--out", str(tmp_path / "o")]
    assert main([*argv, "--overwrite"]) == 0
    assert mine.read_bytes()[:2] == b"PK"  # the policy archive

    gif = _write(tmp_path / "watch.gif")
    assert main(["animate", str(made.run_dir), "--end", "4", "--out", str(gif), "--overwrite"]) == 0
    assert gif.read_bytes()[:6] == b"GIF89a" and gif.stat().st_size > 100

    board = tmp_path / "s"
    shutil.copytree(LEADERBOARD, board)
    assert main([*SUITE, "--no-report", "--overwrite", "--out", str(board)]) == 0
    assert "paper-slow" in (board / "leaderboard.md").read_text()
    capsys.readouterr()


def test_a_command_resumes_its_own_folder_and_rewrites_its_own_files(
    made: Made, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    argv = ["evaluate", str(made.train), "--rule", "nsf", *QUIET, "--out", str(out)]
    assert main(argv) == 0
    before = (out / "protocol.json").read_text()
    assert main([*argv, "--resume"]) == 0
    assert (out / "protocol.json").read_text() == before
    assert json.loads((out / RECORD).read_text())["made_by"] == "evaluate"
    # The report command writes into any folder, its own files only.
    assert main(["report", str(out)]) == 0
    assert main(["animate", str(made.run_dir), "--end", "4"]) == 0  # a run's own folder
    assert main(["animate", str(made.run_dir), "--end", "4"]) == 0
    capsys.readouterr()
