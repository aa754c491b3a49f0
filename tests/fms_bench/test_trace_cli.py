"""fms-bench run --trace and fms-bench animate: the trace through sweeps, executors and
--resume, the GIF, the report's animation, and user errors (one line, exit 2)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

import reports.build
from fms.trace import load_trace
from fms_bench.cli import main

RUN = ["run", "--scenario", "paper-slow", "--dispatcher", "nsf", "--horizon", "600", "--quiet"]


def _run_dir(out: Path, seed: int = 1) -> Path:
    return out / "paper-slow" / "nsf-v0" / f"seed-{seed}"


def _summary(directory: Path) -> dict[str, object]:
    summary = json.loads((directory / "summary.json").read_text())
    return {key: value for key, value in summary.items() if not key.startswith("wall")}


@pytest.fixture(scope="module")
def traced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("traced")
    assert main([*RUN, "--seed", "1", "--trace", "--out", str(out), "--no-report"]) == 0
    return out


def test_a_traced_run_writes_its_trace_and_the_same_summary(traced: Path, tmp_path: Path) -> None:
    assert main([*RUN, "--seed", "1", "--out", str(tmp_path), "--no-report"]) == 0
    assert not (_run_dir(tmp_path) / "trace.npz").exists()
    traced_summary = _summary(_run_dir(traced))
    plain = _summary(_run_dir(tmp_path))
    assert traced_summary.pop("trace") is True and plain.pop("trace") is False
    assert traced_summary == plain
    trace = load_trace(_run_dir(traced) / "trace.npz")
    assert int(trace.delivered[-1]) == plain["assemblies_delivered"]
    assert trace.horizon_s == 600.0 and trace.meta["scenario"] == "paper-slow"


def test_the_trace_goes_through_the_process_pool(tmp_path: Path) -> None:
    argv = [*RUN, "--seeds", "2", "--workers", "2", "--trace", "--out", str(tmp_path)]
    assert main([*argv, "--no-report"]) == 0
    for seed in (1, 2):
        assert load_trace(_run_dir(tmp_path, seed) / "trace.npz").meta["seed"] == seed


def test_the_trace_goes_through_dask(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    argv = [*RUN, "--seed", "3", "--executor", "dask", "--workers", "1", "--trace"]
    assert main([*argv, "--out", str(tmp_path), "--no-report"]) == 0
    assert load_trace(_run_dir(tmp_path, 3) / "trace.npz").meta["seed"] == 3


def test_resume_respects_the_trace_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = [*RUN, "--seed", "1", "--out", str(tmp_path), "--no-report"]
    assert main(base) == 0
    trace = _run_dir(tmp_path) / "trace.npz"
    capsys.readouterr()
    assert main([*base, "--resume", "--trace"]) == 0  # untraced run: run again, traced
    assert "\n1 run(s) in" in capsys.readouterr().out and trace.exists()
    assert main([*base, "--resume", "--trace"]) == 0
    assert "\n0 run(s) in" in capsys.readouterr().out
    trace.unlink()
    assert main([*base, "--resume", "--trace"]) == 0  # its trace lost: run again
    assert "\n1 run(s) in" in capsys.readouterr().out and trace.exists()
    assert main([*base, "--resume"]) == 0  # a traced run is also a complete untraced one
    assert "\n0 run(s) in" in capsys.readouterr().out and trace.exists()


def test_animate_writes_a_gif_with_the_asked_frames(
    traced: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "watch.gif"
    argv = ["animate", str(_run_dir(traced)), "--start", "100", "--end", "120", "--step", "2"]
    assert main([*argv, "--fps", "4", "--out", str(out)]) == 0
    assert f"animation: {out}" in capsys.readouterr().out
    with Image.open(out) as image:
        assert image.n_frames == 10 and image.info["duration"] == 250


def test_animate_writes_into_the_run_directory_by_default(traced: Path) -> None:
    assert main(["animate", str(_run_dir(traced)), "--end", "4"]) == 0
    with Image.open(_run_dir(traced) / "animation.gif") as image:
        assert image.n_frames == 4 and image.info["duration"] == 100  # 10 fps


def _user_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_animate_refuses_bad_input_in_one_line(
    traced: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _run_dir(traced)
    untraced = tmp_path / "untraced"
    assert main([*RUN, "--seed", "1", "--out", str(untraced), "--no-report"]) == 0
    capsys.readouterr()
    plain = _run_dir(untraced)
    assert _user_error(["animate", str(plain)], capsys) == (
        f"fms-bench: error: {plain}: no trace.npz; record one with fms-bench run ... --trace"
    )
    missing = tmp_path / "nowhere"
    assert _user_error(["animate", str(missing)], capsys) == (
        f"fms-bench: error: {missing}: no such run directory"
    )
    assert _user_error(["animate", str(run), "--start", "30", "--end", "30"], capsys) == (
        "fms-bench: error: --start (30 s) must be before --end (30 s)"
    )
    assert _user_error(["animate", str(run), "--end", "700"], capsys) == (
        "fms-bench: error: --end 700 is after the run's horizon (600 s)"
    )
    assert _user_error(["animate", str(run), "--fps", "0"], capsys) == (
        "fms-bench: error: --fps must be a positive number of frames per second (got 0)"
    )
    assert _user_error(["animate", str(run), "--step", "-1"], capsys) == (
        "fms-bench: error: the step between frames must be positive (got -1 s)"
    )
    assert _user_error(["animate", str(run), "--out", str(tmp_path / "a.png")], capsys) == (
        f"fms-bench: error: --out {tmp_path / 'a.png'}: the animation is a GIF, name it *.gif"
    )
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "trace.npz").write_text("not a zip")
    assert _user_error(["animate", str(broken)], capsys) == (
        f"fms-bench: error: {broken / 'trace.npz'}: not a trace (not a numpy .npz archive; "
        "empty or damaged?)"
    )
    assert not list(tmp_path.glob("*.gif"))


def test_the_report_embeds_an_animation_of_a_traced_run(
    traced: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(reports.build, "REPORT_FRAMES", 4)  # 30 in use; 4 keep the test short
    assert main(["report", str(traced), "--out", str(tmp_path / "r")]) == 0
    html = (tmp_path / "r" / "report.html").read_text()
    assert html.count("data:image/gif;base64,") == 1
    assert "The run nsf-v0, seed 1, from its trace, 0 to 4 simulated s" in html
    with Image.open(tmp_path / "r" / "figures" / "paper-slow-run.gif") as image:
        assert image.n_frames == 4
    assert "figures/paper-slow-run.gif" in (tmp_path / "r" / "report.md").read_text()
    untraced = tmp_path / "untraced"
    assert main([*RUN, "--seed", "1", "--out", str(untraced)]) == 0
    assert "image/gif" not in (untraced / "report.html").read_text()


def test_bench_trace_prints_the_ratio_and_the_size_per_hour(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["bench", "--scenario", "paper-slow", "--horizon", "360", "--repeat", "1", "--trace"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "traced / untraced:" in printed
    rows = next(line for line in printed.splitlines() if "trace rows (AGVs, levels)" in line)
    size = next(line for line in printed.splitlines() if line.strip().startswith("trace.npz:"))
    agv_rows, levels_rows = (int(x.replace(",", "")) for x in rows.split(":")[1].split(", "))
    assert agv_rows > levels_rows > 1
    megabytes, per_hour = (float(part.split()[0]) for part in size.split(":")[1].split(", "))
    assert per_hour == pytest.approx(10 * megabytes, abs=0.01)  # 360 s is a tenth of an hour


def test_a_broken_trace_leaves_the_animation_out_of_the_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "broken"
    assert main([*RUN, "--seed", "1", "--trace", "--out", str(out), "--no-report"]) == 0
    (_run_dir(out) / "trace.npz").write_bytes(b"PK\x03\x04 truncated")
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warned) == 1 and warned[0].startswith("fms-bench: warning: "), warned
    assert "animation left out: " in warned[0] and "not a numpy .npz archive" in warned[0]
    html = (out / "report.html").read_text()
    assert "image/gif" not in html and "data:image/png;base64," in html


def test_another_testbed_refuses_trace_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "taxi"
    argv = ["run", "--scenario", "paper-slow", "--scenario", "taxi-rate5", "--horizon", "50"]
    argv += ["--dispatcher", "coop-hrl", "--seed", "1", "--trace", "--out", str(out), "--quiet"]
    assert _user_error(argv, capsys) == (
        "fms-bench: error: scenario 'taxi-rate5' (testbed 'taxi') cannot be traced: --trace "
        "records the plant's AGVs and buffers (testbed 'plant' only)"
    )
    assert not out.exists()  # not even the plant scenario's runs started


def test_a_traced_spec_of_another_testbed_fails_as_a_run_not_a_crash(tmp_path: Path) -> None:
    from fms_bench.runner import DispatcherRecipe, RunSpec, execute
    from testbeds import load_scenario

    taxi = load_scenario("taxi-rate5")
    recipe = DispatcherRecipe.resolve("nearest-passenger")
    spec = RunSpec(scenario=taxi, dispatcher=recipe, seed=1, horizon_s=50, trace=True)
    row = execute(spec, tmp_path)
    assert row["status"] == "failed"
    assert row["error"] == (
        "TestbedError: scenario 'taxi-rate5' (testbed 'taxi') cannot be traced: --trace "
        "records the plant's AGVs and buffers (testbed 'plant' only)"
    )
    assert not (spec.directory(tmp_path) / "trace.npz").exists()


def test_the_plant_testbed_traces_through_its_plug(tmp_path: Path) -> None:
    import dispatchers
    from fms.scenario import load_scenario
    from testbeds import get

    plant = get("plant")
    scenario = load_scenario("paper-breakdowns")
    path = tmp_path / "trace.npz"
    plain = plant.simulate(scenario, dispatchers.make("mod-sttf"), seed=3, horizon=900)
    traced = plant.simulate(
        scenario, dispatchers.make("mod-sttf"), seed=3, horizon=900, trace_path=path
    )
    assert traced == plain
    trace = load_trace(path)
    assert int(trace.delivered[-1]) == plain.summary["assemblies_delivered"]
    assert trace.meta["scenario"] == "paper-breakdowns" and trace.meta["n_agvs"] == 6
    assert not list(tmp_path.glob(".trace.tmp-*"))  # written under a temporary name, renamed
