"""The sharp edges: a user's mistake is one line on stderr and exit 2, before any run.

Each test is a mistake a new user made on a plant of their own (``user_plant``: 3 machines,
34 locations) or with a hostile input.
"""

from __future__ import annotations

import builtins
import errno
import os
import stat
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from testkit import one_line_exit_2 as _one_line_exit_2

from fms_bench.cli import main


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


# --------------------------------------------------------------------------- read-only folders


@pytest.fixture
def read_only(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[Path], None]]:
    """``freeze(folder)`` makes a folder and everything in it read-only for this process.

    With chmod for a user other than root; root writes anywhere, so for root the writes,
    renames and removals the CLI could make under a frozen folder fail as they would.
    """
    frozen: list[Path] = []

    def blocked(path: Any) -> bool:
        target = Path(os.fsdecode(path)).absolute()
        return any(target == f or f in target.parents for f in frozen)

    def deny(path: Any) -> None:
        raise PermissionError(errno.EACCES, "Permission denied", os.fsdecode(path))

    if os.geteuid() == 0:
        real_open, real_builtin_open = os.open, builtins.open
        writes = os.O_CREAT | os.O_WRONLY | os.O_RDWR | os.O_APPEND | os.O_TRUNC

        def fake_open(path: Any, flags: int, *args: Any, **kwargs: Any) -> int:
            if flags & writes and blocked(path):
                deny(path)
            return real_open(path, flags, *args, **kwargs)

        def fake_builtin_open(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
            writing = set(mode) & set("wax+")
            if writing and isinstance(file, str | bytes | os.PathLike) and blocked(file):
                deny(file)
            return real_builtin_open(file, mode, *args, **kwargs)

        def guard(real: Callable[..., Any]) -> Callable[..., Any]:
            def fake(path: Any, *args: Any, **kwargs: Any) -> Any:
                if blocked(path) or any(blocked(a) for a in args if isinstance(a, str | Path)):
                    deny(path)
                return real(path, *args, **kwargs)

            return fake

        monkeypatch.setattr(os, "open", fake_open)
        monkeypatch.setattr(builtins, "open", fake_builtin_open)
        for name in ("mkdir", "replace", "rename", "unlink", "remove", "rmdir", "chmod"):
            monkeypatch.setattr(os, name, guard(getattr(os, name)))

    def freeze(folder: Path) -> None:
        frozen.append(folder.absolute())
        if os.geteuid() != 0:
            for path in [folder, *folder.rglob("*")]:
                path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))

    yield freeze
    monkeypatch.undo()
    for folder in frozen:
        for path in [folder, *folder.rglob("*")]:
            path.chmod(path.stat().st_mode | stat.S_IWUSR)


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {
        str(path.relative_to(folder)): (path.read_bytes(), path.stat().st_mtime_ns)
        for path in sorted(folder.rglob("*"))
        if path.is_file()
    }


@pytest.fixture
def sweep(user_plant: Any, tmp_path: Path) -> tuple[Path, list[str]]:
    """A finished sweep of the user plant, and the command line that made it."""
    out = tmp_path / "sweep"
    argv = [*_run(user_plant.scenario, out), "--workers", "1"]
    assert main([arg for arg in argv if arg != "--no-report"]) == 0  # with its report
    return out, argv


def test_report_out_that_is_a_file_exits_2(
    sweep: tuple[Path, list[str]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, _ = sweep
    existing = tmp_path / "report.txt"
    existing.write_text("mine")
    line = _one_line_exit_2(["report", str(out), "--out", str(existing)], capsys)
    assert line == f"--out {existing}: exists and is not a directory"
    assert existing.read_text() == "mine"


def test_a_read_only_out_exits_2_before_any_run(
    tmp_path: Path,
    user_plant: Any,
    read_only: Callable[[Path], None],
    capsys: pytest.CaptureFixture[str],
) -> None:
    parent = tmp_path / "locked"
    parent.mkdir()
    read_only(parent)
    line = _one_line_exit_2(_run(user_plant.scenario, parent / "new"), capsys)
    assert line == f"--out {parent / 'new'}: cannot write there (Permission denied)"


def test_resume_and_report_on_a_read_only_sweep_exit_2_and_touch_nothing(
    sweep: tuple[Path, list[str]],
    read_only: Callable[[Path], None],
    capsys: pytest.CaptureFixture[str],
) -> None:
    out, argv = sweep
    before = _snapshot(out)
    assert "report.html" in before and "results.csv" in before
    read_only(out)
    line = _one_line_exit_2([*argv, "--resume"], capsys)
    assert line == f"--out {out}: cannot write there (Permission denied)"
    line = _one_line_exit_2(["report", str(out)], capsys)
    assert line == (
        f"report folder (the first DIR; give --out) {out}: cannot write there (Permission denied)"
    )
    line = _one_line_exit_2(["report", str(out), "--out", str(out / "again")], capsys)
    assert line == f"--out {out / 'again'}: cannot write there (Permission denied)"
    assert _snapshot(out) == before


def test_list_keeps_its_columns_aligned_for_long_ids(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = lines[lines.index("dispatchers:") + 1 :]
    assert any(len(row.split()[0]) > 14 for row in rows)  # coop-hrl-nav-v0
    # The family column starts at the same place on every row, and so do the summaries.
    family_at = {row.index(row.split()[1], len(row.split()[0]) + 2) for row in rows}
    assert len(family_at) == 1
    scenarios = lines[1 : lines.index("dispatchers:")]
    assert {row.index(row.split()[1]) for row in scenarios} == family_at


def test_a_plugin_load_error_names_the_plugins_distribution(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from dispatchers import registry

    spec = registry.DispatcherSpec(
        id="gone-v0", entry_point="no_such_module_fms:Rule", family="plugin", source="acme-rules"
    )
    registry.load_plugins()
    monkeypatch.setitem(registry._registry, spec.id, spec)
    argv = ["run", "--dispatcher", "gone", "--out", str(tmp_path / "o"), "--quiet"]
    assert _one_line_exit_2(argv, capsys) == (
        "dispatcher 'gone-v0': cannot load entry point 'no_such_module_fms:Rule' "
        "(from acme-rules): No module named 'no_such_module_fms'"
    )


def test_a_seed_beyond_64_bits_exits_2_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    argv = ["run", "--dispatcher", "nsf", "--horizon", "100", "--out", str(out), "--quiet"]
    with pytest.raises(SystemExit) as info:
        main([*argv, "--seed", "99999999999999999999999"])
    assert info.value.code == 2
    assert capsys.readouterr().err.splitlines() == [  # one line, no usage block
        "fms-bench: error: run: argument --seed: must be <= 9223372036854775807 (2**63 - 1) "
        "(got 99999999999999999999999) (see fms-bench run --help)"
    ]
    assert not out.exists()
    # The largest seed allowed goes through the runs and the report.
    assert main([*argv, "--seed", str(2**63 - 1)]) == 0
    assert (out / "report.html").is_file()


def test_resume_with_a_changed_scenario_refuses_to_replace_finished_runs(
    sweep: tuple[Path, list[str]], user_plant: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    out, argv = sweep
    before = _snapshot(out)
    text = user_plant.scenario.read_text().replace("[20.0, 20.0, 20.0]", "[20.0, 20.0, 21.0]")
    user_plant.scenario.write_text(text)
    line = _one_line_exit_2([*argv, "--resume"], capsys)
    assert line == (
        f"--resume: {out / 'user-plant/nsf-v0/seed-1'} holds a finished run of other settings: "
        "its scenario.toml differs from scenario 'user-plant' as resolved now; resume with the "
        "sweep's own settings, or choose another --out"
    )
    assert _snapshot(out) == before


def test_a_warmup_not_shorter_than_the_horizon_is_one_warning_line(
    user_plant: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [*_run(user_plant.scenario, tmp_path / "o"), "--seed", "1", "--seed", "2"]
    argv[argv.index("300")] = "1000"  # the scenario's warmup_s is the default, 1000 s
    assert main(argv) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert warnings == [
        "fms-bench: warning: scenario 'user-plant': metrics.warmup_s = 1000 s is not shorter "
        "than --horizon 1000 s, so throughput is measured from 0 s (summary.json says "
        "warmup_s = 0)"
    ]
    argv[argv.index("1000")] = "1000.5"
    assert main([*argv, "--out", str(tmp_path / "p")]) == 0
    assert "warning" not in capsys.readouterr().err


def test_a_single_run_in_process_says_so_in_provenance_and_report(
    user_plant: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json

    monkeypatch.setattr(os, "cpu_count", lambda: 2)  # the default --workers: the cores
    out = tmp_path / "o"
    argv = [arg for arg in _run(user_plant.scenario, out) if arg != "--no-report"]
    assert main(argv) == 0
    record = json.loads((out / "user-plant/nsf-v0/seed-1/provenance.json").read_text())
    assert (record["executor"]["kind"], record["executor"]["workers"]) == ("in-process", 1)
    report = (out / "report.md").read_text()
    assert "in-process x1" in report and "local x2" not in report


def test_a_dispatcher_that_refuses_a_suite_scenario_exits_2_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], test_plugins: list[str]
) -> None:
    out = tmp_path / "zones"
    argv = ["run", "--scenario", "plant8-zones", "--dispatcher", "nsf", "--dispatcher"]
    line = _one_line_exit_2([*argv, "no-zones", "--out", str(out)], capsys)
    assert line == (
        "--dispatcher no-zones-v0 cannot run scenario 'plant8-zones': "
        "no-zones cannot drive a plant under zone control"
    )
    assert not out.exists()


def test_every_learner_passes_the_fit_check_under_zone_control(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The learners refused zone control with several AGVs until they made way
    # (learners.agv_zones); now none is refused, so a run starts and exits 0.
    out = tmp_path / "zones"
    argv = ["run", "--scenario", "paper-slow-zones", "--horizon", "50", "--quiet", "--no-report"]
    for name in ("single-hrl", "flat-q", "selfish-hrl", "coop-hrl", "com-coop-hrl"):
        argv += ["--dispatcher", name]
    assert main([*argv, "--workers", "1", "--out", str(out)]) == 0
    assert len(list(out.glob("paper-slow-zones/*/seed-1/summary.json"))) == 5


def test_the_fit_check_leaves_other_errors_to_the_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Only a ValueError from binding is a refusal; anything else is the run's to record."""
    import fms_bench.cli.checks

    def broken(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("a plugin that breaks in bind")

    monkeypatch.setattr(fms_bench.cli.checks, "Plant", broken)
    argv = ["run", "--dispatcher", "nsf", "--horizon", "300", "--workers", "1", "--no-report"]
    assert main([*argv, "--quiet", "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "paper" / "nsf-v0" / "seed-1" / "summary.json").exists()
