"""Sweeps: executors give identical results, resume skips finished runs, failures are recorded."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from fms.run import simulate
from fms.scenario import load_scenario
from fms_bench.cli import main
from fms_bench.executors import InProcess
from fms_bench.runner import RunSpec, simulate_in_chunks
from fms_bench.sweep import SweepProgress, expected_cost, run_sweep, run_sweeps

SWEEP = ["run", "--dispatcher", "fcfs", "--dispatcher", "nsf", "--seeds", "3", "--horizon", "5000"]


def _results(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open() as handle:
        return list(csv.DictReader(handle))


def _values(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if not k.startswith("wall")} for row in rows]


def _mtimes(out: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in sorted(out.glob("*/*/seed-*/*"))}


@pytest.fixture(scope="module")
def in_process(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The done-when sweep, run one run after another in this process, with its report."""
    out = tmp_path_factory.mktemp("sweep") / "in-process"
    assert main([*SWEEP, "--workers", "1", "--out", str(out)]) == 0
    return out


def test_the_sweep_writes_six_runs_results_and_the_report(in_process: Path) -> None:
    runs = sorted(p.relative_to(in_process).as_posix() for p in in_process.glob("*/*/seed-*"))
    assert runs == [f"paper/{d}/seed-{s}" for d in ("fcfs-v0", "nsf-v0") for s in (1, 2, 3)]
    for run in runs:
        assert (in_process / run / "summary.json").exists()
    rows = _results(in_process)
    assert [(r["dispatcher"], r["seed"], r["status"]) for r in rows] == [
        (d, str(s), "ok") for d in ("fcfs-v0", "nsf-v0") for s in (1, 2, 3)
    ]
    page = (in_process / "report.html").read_text()
    assert "<table>" in page and "fcfs-v0" in page and "nsf-v0" in page
    # Learning curves smoothed and raw, the Welch plot, the plant.
    assert page.count('src="data:image/png;base64,') == 4
    figures = sorted(p.name for p in (in_process / "figures").iterdir())
    assert figures == [
        "paper-learning-curves-raw.png",
        "paper-learning-curves.png",
        "paper-plant.png",
        "paper-welch.png",
    ]


def test_a_local_pool_gives_the_same_results(in_process: Path, tmp_path: Path) -> None:
    out = tmp_path / "pool"
    assert main([*SWEEP, "--workers", "2", "--out", str(out), "--no-report"]) == 0
    assert _values(_results(out)) == _values(_results(in_process))
    prov = json.loads((out / "paper/nsf-v0/seed-2/provenance.json").read_text())
    assert prov["executor"]["kind"] == "local" and prov["executor"]["workers"] == 2
    assert prov["command_line"][:2] == ["fms-bench", "run"]


def test_dask_gives_the_same_results(in_process: Path, tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    out = tmp_path / "dask"
    argv = [*SWEEP, "--executor", "dask", "--workers", "2", "--out", str(out), "--no-report"]
    assert main(argv) == 0
    assert _values(_results(out)) == _values(_results(in_process))
    for run in in_process.glob("*/*/seed-*"):
        ours = json.loads((run / "summary.json").read_text())
        theirs = json.loads((out / run.relative_to(in_process) / "summary.json").read_text())
        assert {k: v for k, v in ours.items() if not k.startswith("wall")} == {
            k: v for k, v in theirs.items() if not k.startswith("wall")
        }


def test_resume_does_no_work(
    in_process: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _mtimes(in_process)
    results = (in_process / "results.csv").read_text()
    capsys.readouterr()
    assert main([*SWEEP, "--out", str(in_process), "--resume", "--no-report"]) == 0
    assert _mtimes(in_process) == before
    assert (in_process / "results.csv").read_text() == results
    err = capsys.readouterr().err
    assert "6 run(s) into" in err and "0 to run, 6 already complete" in err


def test_resume_reruns_missing_runs_and_refuses_changed_ones(
    in_process: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "partial"
    base = ["run", "--dispatcher", "nsf", "--seeds", "2", "--horizon", "1500", "--no-report"]
    assert main([*base, "--workers", "1", "--out", str(out)]) == 0
    (out / "paper/nsf-v0/seed-2/summary.json").unlink()
    kept = (out / "paper/nsf-v0/seed-1/summary.json").stat().st_mtime_ns
    assert main([*base, "--seeds", "3", "--out", str(out), "--resume", "--workers", "1"]) == 0
    assert (out / "paper/nsf-v0/seed-1/summary.json").stat().st_mtime_ns == kept
    assert [r["seed"] for r in _results(out)] == ["1", "2", "3"]
    # A different horizon is a different run: --resume refuses to replace the finished ones.
    capsys.readouterr()
    assert main([*base, "--horizon", "1200", "--out", str(out), "--resume"]) == 2
    assert capsys.readouterr().err == (
        f"fms-bench: error: --resume: {out / 'paper/nsf-v0/seed-1'} holds a finished run of "
        "other settings: horizon_s is 1500.0 there, 1200.0 now (and 1 more); resume with the "
        "sweep's own settings, or choose another --out\n"
    )
    assert (out / "paper/nsf-v0/seed-1/summary.json").stat().st_mtime_ns == kept


def test_an_existing_sweep_is_not_overwritten_without_resume(
    in_process: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*SWEEP, "--out", str(in_process)]) == 2
    err = capsys.readouterr().err
    assert "already holds results" in err and "--resume" in err and "Traceback" not in err


def test_a_failing_plugin_is_recorded_and_the_others_reported(
    test_plugins: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "boom"
    argv = ["run", "--dispatcher", "boom", "--dispatcher", "nsf", "--seeds", "2"]
    assert main([*argv, "--horizon", "1500", "--workers", "2", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "2 run(s) failed" in err
    assert "paper-boom-v0-seed1" in err and "paper-boom-v0-seed2" in err
    assert "RuntimeError: boom at t > 100 s" in err
    rows = {(r["dispatcher"], r["seed"]): r for r in _results(out)}
    assert rows["boom-v0", "1"]["status"] == "failed"
    assert rows["boom-v0", "1"]["error"] == "RuntimeError: boom at t > 100 s"
    assert rows["nsf-v0", "2"]["status"] == "ok" and rows["nsf-v0", "2"]["error"] == ""
    error = json.loads((out / "paper/boom-v0/seed-1/error.json").read_text())
    assert error["type"] == "RuntimeError" and error["message"] == "boom at t > 100 s"
    assert "Traceback" in error["traceback"] and "fms_bench_test_plugins" in error["traceback"]
    assert not (out / "paper/boom-v0/seed-1/summary.json").exists()
    page = (out / "report.html").read_text()
    assert "Failed runs" in page and "boom at t &gt; 100 s" in page and "nsf-v0" in page
    # --resume reruns the failed runs only.
    kept = (out / "paper/nsf-v0/seed-1/summary.json").stat().st_mtime_ns
    assert main([*argv, "--horizon", "1500", "--out", str(out), "--resume", "--no-report"]) == 1
    assert (out / "paper/nsf-v0/seed-1/summary.json").stat().st_mtime_ns == kept
    assert "2 to run, 2 already complete" in capsys.readouterr().err


def test_ctrl_c_keeps_the_finished_runs(
    test_plugins: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "interrupted"
    argv = ["run", "--dispatcher", "nsf", "--dispatcher", "interrupting", "--seed", "1"]
    assert main([*argv, "--horizon", "600", "--workers", "1", "--out", str(out)]) == 130
    assert "interrupted: 1 run(s) finished" in capsys.readouterr().err
    assert [(r["dispatcher"], r["status"]) for r in _results(out)] == [("nsf-v0", "ok")]
    assert not (out / "paper/interrupting-v0/seed-1/summary.json").exists()
    assert not (out / "report.html").exists()


def test_a_killed_worker_is_recorded_and_its_runs_rerun(
    test_plugins: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "killed"
    argv = ["run", "--dispatcher", "dying", "--dispatcher", "nsf", "--seed", "1"]
    assert main([*argv, "--horizon", "600", "--workers", "2", "--out", str(out)]) == 1
    assert "worker process died" in capsys.readouterr().err
    rows = {r["dispatcher"]: r for r in _results(out)}
    assert rows["dying-v0"]["status"] == "failed"
    assert "worker process died (BrokenProcessPool)" in rows["dying-v0"]["error"]
    assert rows["nsf-v0"]["status"] == "ok" or "BrokenProcessPool" in rows["nsf-v0"]["error"]
    resume = ["run", "--dispatcher", "nsf", "--seed", "1", "--horizon", "600", "--resume"]
    assert main([*resume, "--out", str(out), "--no-report"]) == 0
    assert json.loads((out / "paper/nsf-v0/seed-1/summary.json").read_text())["seed"] == 1


def test_chunked_runs_are_bit_identical_to_simulate() -> None:
    scenario = load_scenario("paper-slow")
    spec = RunSpec(scenario=scenario, dispatcher="hqf", seed=3, horizon_s=2345.6)
    reached: list[float] = []
    outcome = simulate_in_chunks(spec, spec.recipe.build(), reached.append)
    reference = simulate(scenario, spec.recipe.build(), seed=3, horizon_s=2345.6)
    # The testbed adds what every testbed's summary names (docs/testbeds.md section 3).
    added = {"testbed", "horizon_unit", "headline", "headline_value"}
    assert {k: v for k, v in outcome.summary.items() if k not in added} == reference.summary
    assert outcome.summary["headline_value"] == reference.summary["throughput_per_min"]
    assert outcome.rows == reference.timeseries
    assert len(reached) == 50 and reached[-1] == 2345.6
    assert reached == sorted(reached)


def test_progress_counts_runs_in_fractions() -> None:
    scenario = load_scenario("paper")
    specs = [RunSpec(scenario=scenario, dispatcher="nsf", seed=s, horizon_s=1000.0) for s in (1, 2)]
    stream = io.StringIO()
    progress = SweepProgress(specs, 2, bar=True, quiet=False, stream=stream)
    progress.advance(0, 500.0)
    progress.advance(1, 250.0)
    assert progress._bar.n == pytest.approx(0.75)
    progress.finished(0, {"status": "ok", "throughput_per_min": 1.0, "wall_s": 0.1})
    assert progress._bar.n == pytest.approx(1.25)
    progress.close()
    assert "runs" in stream.getvalue() and "nsf/s2 25%" in stream.getvalue()
    lines = io.StringIO()
    plain = SweepProgress(specs, 2, bar=False, quiet=False, stream=lines)
    plain.advance(0, 500.0)
    plain.finished(1, {"status": "failed", "error": "RuntimeError: x"})
    assert lines.getvalue() == "[1/2] paper nsf-v0 seed 2: FAILED: RuntimeError: x\n"
    silent = io.StringIO()
    SweepProgress(specs, 2, bar=True, quiet=True, stream=silent).finished(
        0, {"status": "ok", "throughput_per_min": 1.0, "wall_s": 0.1}
    )
    assert silent.getvalue() == ""


def test_seed_and_seeds_together_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--seed", "1", "--seeds", "3"]) == 2
    assert "either --seed (repeatable) or --seeds N" in capsys.readouterr().err


def test_dask_missing_is_one_clear_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import fms_bench.cli.checks

    monkeypatch.setattr(fms_bench.cli.checks, "dask_available", lambda: False)
    assert main(["run", "--executor", "dask", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "install 'fms-bench[distributed]'" in err
    assert not (tmp_path / "x").exists()


def test_scheduler_needs_dask(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--scheduler", "tcp://127.0.0.1:8786"]) == 2
    assert "--scheduler ADDRESS needs --executor dask" in capsys.readouterr().err


def test_dask_on_an_existing_cluster(in_process: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        out = tmp_path / "cluster"
        argv = ["run", "--dispatcher", "nsf", "--seed", "2", "--horizon", "5000", "--no-report"]
        argv += ["--executor", "dask", "--scheduler", cluster.scheduler_address]
        assert main([*argv, "--out", str(out)]) == 0
    ours = [r for r in _results(in_process) if r["dispatcher"] == "nsf-v0" and r["seed"] == "2"]
    assert _values(_results(out)) == _values(ours)
    prov = json.loads((out / "paper/nsf-v0/seed-2/provenance.json").read_text())
    assert prov["executor"]["scheduler"] == cluster.scheduler_address


def test_sweeps_run_on_one_executor_costliest_first_give_each_folder_its_own_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = load_scenario("paper")

    def spec(dispatcher: str, seed: int, horizon: float) -> RunSpec:
        return RunSpec(scenario=scenario, dispatcher=dispatcher, seed=seed, horizon_s=horizon)

    first = [spec("nsf", 1, 300.0), spec("fcfs", 1, 900.0)]
    second = [spec("nsf", 2, 600.0)]
    results = run_sweeps(
        [(first, tmp_path / "a"), (second, tmp_path / "b")],
        InProcess(),
        resume=False,
        bar=False,
        quiet=False,
        longest_first=True,
    )
    # One run after another, the longest horizon first, whichever sweep it belongs to.
    lines = capsys.readouterr().err.splitlines()
    assert [line.split("] ")[1].split(":")[0] for line in lines] == [
        "paper fcfs-v0 seed 1",
        "paper nsf-v0 seed 2",
        "paper nsf-v0 seed 1",
    ]
    assert [sorted(r.ran) for r in results] == [[0, 1], [0]]
    assert [(row["dispatcher"], row["seed"]) for row in results[0].rows] == [
        ("nsf-v0", 1),
        ("fcfs-v0", 1),
    ]
    assert [row["dispatcher"] for row in _results(tmp_path / "b")] == ["nsf-v0"]
    # The same rows as a sweep of its own, run in its own order.
    alone = run_sweep(first, tmp_path / "alone", InProcess(), resume=False, bar=False, quiet=True)
    assert _values(_results(tmp_path / "alone")) == _values(_results(tmp_path / "a"))
    assert not alone.failed and not results[0].failed
    # Resumed, nothing is left to run in either folder.
    again = run_sweeps(
        [(first, tmp_path / "a"), (second, tmp_path / "b")],
        InProcess(),
        resume=True,
        bar=False,
        quiet=True,
    )
    assert [len(r.skipped) for r in again] == [2, 1] and all(not r.ran for r in again)
    assert expected_cost(spec("nsf", 1, 100.0)) == 100.0
