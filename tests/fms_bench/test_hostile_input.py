"""Careless and hostile input, command by command: one line, exit 2, nothing on disk changed.

Each case builds a folder of files (a copy of a real run, then damaged as a user might
damage it), runs one command line against it, and asserts what every user's mistake gets:
exit code 2, exactly one line on stderr (``fms-bench: error: ...``), no traceback, and the
folder exactly as it was (the sha256 of every file before and after, and no file added).
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from fms_bench.cli import main

Setup = Callable[[Path], None]
"""Writes a case's files into its (empty) folder."""


def _checksums(root: Path) -> dict[str, str]:
    return {
        str(path.relative_to(root)): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted(root.rglob("*"))
        if path.is_file()
    }


@pytest.fixture(scope="module")
def traced_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished, traced NSF run on ``paper`` (600 s): its sweep folder."""
    out = tmp_path_factory.mktemp("traced") / "sweep"
    argv = ["run", "--scenario", "paper", "--dispatcher", "nsf", "--seeds", "1"]
    assert main([*argv, "--horizon", "600", "--trace", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished ``fms-bench train`` of coop-hrl on ``paper`` (600 s): its folder."""
    out = tmp_path_factory.mktemp("trained") / "train"
    argv = ["train", "--scenario", "paper", "--dispatcher", "coop-hrl", "--seeds", "1"]
    assert main([*argv, "--horizon", "600", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def trained_taxi(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished ``fms-bench train`` of coop-hrl on ``taxi-rate10`` (2,000 steps)."""
    out = tmp_path_factory.mktemp("taxi") / "taxi"
    argv = ["train", "--scenario", "taxi-rate10", "--dispatcher", "coop-hrl", "--seeds", "1"]
    assert main([*argv, "--horizon", "2000", "--out", str(out), "--quiet"]) == 0
    return out


def _run_folder(sweep: Path) -> Path:
    return next(sweep.glob("*/*/seed-*"))


def _experiment(folder: Path, extra: str) -> None:
    (folder / "exp").mkdir()
    (folder / "exp" / "mine.toml").write_text(
        f'title = "mine"\nclaim = "a claim"\n{extra}\n'
        '[[runs]]\nscenario = "paper"\ndispatchers = ["nsf"]\n'
    )


def _place(source: Path, folder: Path) -> None:
    shutil.copytree(source, folder / source.name)


def _copy(source: Path, folder: Path) -> Path:
    copy = folder / source.name
    shutil.copytree(source, copy)
    return copy


EPSILON_TYPO = 'epsilon={Rooot = 0.1, "*" = 0.2}'
"""An exploration table whose Root entry is misspelt (it would fall to ``"*"`` unsaid)."""

CASES: dict[str, tuple[str, list[str], str]] = {
    # name: (setup, argv with {f} for the case's folder, what the line must say)
    "animate an empty trace": (
        "empty-trace",
        ["animate", "{f}/sweep/paper/nsf-v0/seed-1", "--out", "{f}/a.gif"],
        "not a trace (not a numpy .npz archive",
    ),
    "animate a trace of random bytes": (
        "random-trace",
        ["animate", "{f}/sweep/paper/nsf-v0/seed-1", "--out", "{f}/a.gif"],
        "not a trace (not a numpy .npz archive",
    ),
    "report a sweep whose only summary.json is corrupt": (
        "corrupt-summary",
        ["report", "{f}/sweep"],
        "no readable run files under",
    ),
    "evaluate a training run whose summary.json is corrupt": (
        "corrupt-trained-summary",
        ["evaluate", "{f}/train", "--out", "{f}/eval", "--seeds", "1", "--horizon", "600"],
        "summary.json: unreadable",
    ),
    "an experiment with seeds = 0": (
        "experiment-seeds-0",
        ["reproduce", "--experiments", "{f}/exp", "--out", "{f}/repro"],
        "key 'seeds' must be a whole number >= 1, not 0",
    ),
    "an experiment with a negative horizon": (
        "experiment-negative-horizon",
        ["reproduce", "--experiments", "{f}/exp", "--out", "{f}/repro"],
        "key 'horizon_s' must be a number > 0, not -600.0",
    ),
    "evaluate with a learner as its rule": (
        "trained",
        ["evaluate", "{f}/train", "--rule", "selfish-hrl", "--out", "{f}/eval", "--seeds", "1"],
        "--rule selfish-hrl-v0: a learner, not a rule",
    ),
    "evaluate a taxi training with a fractional horizon": (
        "trained-taxi",
        ["evaluate", "{f}/taxi", "--out", "{f}/eval", "--seeds", "1", "--horizon", "1.5"],
        "--horizon 1.5: scenario 'taxi-rate10' counts whole steps",
    ),
    "the suite on a taxi scenario": (
        "nothing",
        ["suite", "--scenario", "taxi-rate10", "--dispatcher", "nsf", "--out", "{f}/suite"],
        "scenario 'taxi-rate10' is a taxi scenario; the suite and its leaderboard score",
    ),
    "the suite on the trash task": (
        "nothing",
        ["suite", "--scenario", "trash", "--out", "{f}/suite"],
        "scenario 'trash' is a trash scenario",
    ),
    "bench on a taxi scenario": (
        "nothing",
        ["bench", "--scenario", "taxi-rate10"],
        "bench times the plant model; scenario 'taxi-rate10' is a taxi scenario",
    ),
    "bench on the trash task": ("nothing", ["bench", "--scenario", "trash"], "a trash scenario"),
    "bench with the trash task's rule": (
        "nothing",
        ["bench", "--dispatcher", "nearest-can"],
        "dispatcher 'nearest-can-v0' does not run on the plant",
    ),
    "bench-sweep on a taxi scenario": (
        "nothing",
        ["bench-sweep", "--scenario", "taxi-rate10"],
        "bench-sweep times the plant model",
    ),
    "an unknown scenario name": (
        "nothing",
        ["run", "--scenario", "taxi-rate1", "--out", "{f}/o"],
        "did you mean 'taxi-rate10'? built-ins (plant: paper,",
    ),
    "a horizon no run would finish": (
        "nothing",
        ["run", "--horizon", "1e20", "--out", "{f}/o"],
        "argument --horizon: must be at most 1e+09",
    ),
    "run with a misspelt subtask in the exploration table": (
        "nothing",
        ["run", "--dispatcher", "coop-hrl", "--out", "{f}/o", "--set", EPSILON_TYPO],
        "epsilon: no subtask is named 'Rooot'; did you mean 'Root'?",
    ),
    "train with a misspelt subtask in the exploration table": (
        "nothing",
        ["train", "--dispatcher", "coop-hrl", "--out", "{f}/o", "--set", EPSILON_TYPO],
        "epsilon: no subtask is named 'Rooot'",
    ),
    "evaluate with a misspelt subtask in the exploration table": (
        "trained",
        ["evaluate", "{f}/train", "--out", "{f}/eval", "--seeds", "1", "--set", EPSILON_TYPO],
        "epsilon: no subtask is named 'Rooot'",
    ),
    "evaluate a policy under another state abstraction": (
        "trained",
        [
            "evaluate",
            "{f}/train",
            "--out",
            "{f}/eval",
            "--seeds",
            "1",
            "--set",
            'root_abstraction="located"',
        ],
        "policy saved with root_abstraction='paper', this run has root_abstraction='located'",
    ),
    "evaluate a policy under another discount": (
        "trained",
        ["evaluate", "{f}/train", "--out", "{f}/eval", "--seeds", "1", "--set", "gamma=0.9"],
        "policy saved with gamma=0.99, this run has gamma=0.9",
    ),
    "a boolean rule setting given as a string": (
        "nothing",
        ["run", "--dispatcher", "multi-attribute", "--out", "{f}/o", "--set", 'reassign="false"'],
        "reassign must be true or false (got 'false')",
    ),
    "a count given as a boolean": (
        "nothing",
        ["run", "--dispatcher", "sttf-reassign", "--out", "{f}/o", "--set", "min_gain=true"],
        "min_gain must be an integer >= 1 (got True)",
    ),
    "a weight given as a boolean": (
        "nothing",
        ["run", "--dispatcher", "multi-attribute", "--out", "{f}/o", "--set", "weights={age=true}"],
        "weights.age must be a number >= 0 (got True)",
    ),
    "a table given as a number": (
        "nothing",
        ["run", "--dispatcher", "multi-attribute", "--out", "{f}/o", "--set", "weights=3"],
        "weights must be a table of attribute = weight (got 3)",
    ),
    "a Dask scheduler address that is none": (
        "nothing",
        ["run", "--executor", "dask", "--scheduler", "x", "--horizon", "100", "--out", "{f}/o"],
        "cannot connect to Dask at x",
    ),
    "animate a taxi run": (
        "trained-taxi",
        ["animate", "{f}/taxi/taxi-rate10/coop-hrl-v0/seed-1", "--out", "{f}/a.gif"],
        "a taxi run; only the plant's runs are traced and animated",
    ),
    "an experiment with a misspelt key": (
        "experiment-misspelt-key",
        ["reproduce", "--experiments", "{f}/exp", "--out", "{f}/repro"],
        "seed: unknown key; did you mean 'seeds'?",
    ),
    "evaluate a taxi policy under another Root state": (
        "trained-taxi",
        [
            "evaluate",
            "{f}/taxi",
            "--out",
            "{f}/eval",
            "--seeds",
            "1",
            "--set",
            'root_state="paper"',
        ],
        "policy saved with root_state='waiting', this run has root_state='paper'",
    ),
    "run --horizon 0": ("nothing", ["run", "--horizon", "0"], "run: argument --horizon"),
    "run --seeds 0": ("nothing", ["run", "--seeds", "0"], "run: argument --seeds"),
    "run --workers 0": ("nothing", ["run", "--workers", "0"], "run: argument --workers"),
    "no command at all": ("nothing", [], "the following arguments are required: COMMAND"),
    "evaluate without its folder": ("nothing", ["evaluate"], "evaluate: the following"),
    "an unknown option": ("nothing", ["run", "--bogus"], "unrecognized arguments: --bogus"),
}
"""The cases, each a class of mistake (the module docstring says what each must get)."""


def _setups(traced: Path, trained: Path, taxi: Path) -> dict[str, Setup]:
    def empty_trace(folder: Path) -> None:
        (_run_folder(_copy(traced, folder)) / "trace.npz").write_bytes(b"")

    def random_trace(folder: Path) -> None:
        (_run_folder(_copy(traced, folder)) / "trace.npz").write_bytes(bytes(range(256)) * 2)

    def corrupt_summary(folder: Path) -> None:
        (_run_folder(_copy(traced, folder)) / "summary.json").write_text("{not json")

    def corrupt_trained_summary(folder: Path) -> None:
        (_run_folder(_copy(trained, folder)) / "summary.json").write_text("{not json")

    return {
        "empty-trace": empty_trace,
        "random-trace": random_trace,
        "corrupt-summary": corrupt_summary,
        "corrupt-trained-summary": corrupt_trained_summary,
        "experiment-seeds-0": lambda folder: _experiment(folder, "seeds = 0"),
        "experiment-negative-horizon": lambda folder: _experiment(folder, "horizon_s = -600"),
        "experiment-misspelt-key": lambda folder: _experiment(folder, "seed = 3"),
        "trained": lambda folder: _place(trained, folder),
        "trained-taxi": lambda folder: _place(taxi, folder),
        "nothing": lambda folder: None,
    }


@pytest.mark.parametrize("name", list(CASES))
def test_a_mistake_is_one_line_exit_2_and_nothing_changes(
    name: str,
    traced_run: Path,
    trained_run: Path,
    trained_taxi: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    setup, argv, expected = CASES[name]
    folder = tmp_path / "case"
    folder.mkdir()
    _setups(traced_run, trained_run, trained_taxi)[setup](folder)
    before = _checksums(folder)
    capsys.readouterr()
    try:
        code = main([part.replace("{f}", str(folder)) for part in argv])
    except SystemExit as exit_:  # argparse's own checks exit from the parser
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("fms-bench: error: ") and expected in lines[0], lines[0]
    assert _checksums(folder) == before


def test_a_report_beside_a_damaged_trace_warns_in_one_line(
    traced_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = _copy(traced_run, tmp_path)
    (_run_folder(sweep) / "trace.npz").write_bytes(b"")
    capsys.readouterr()
    assert main(["report", str(sweep)]) == 0  # the report goes on without the animation
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("fms-bench: warning: "), err
    assert "animation left out" in err[0] and "site-packages" not in err[0]


def test_a_taxi_evaluation_writes_its_report_and_scores_in_its_own_measure(
    trained_taxi: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    argv = ["evaluate", str(trained_taxi), "--out", str(out), "--seeds", "1"]
    assert main([*argv, "--horizon", "3000", "--quiet"]) == 0
    assert (out / "report.html").is_file()
    table = capsys.readouterr().out
    row = next(line for line in table.splitlines() if line.startswith("taxi-rate10  coop"))
    assert "(throughput_per_5000_steps)" in row  # in the score column, not under thr/min
