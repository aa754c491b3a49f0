"""The report: built from run files alone, self-contained, with the right numbers."""

from __future__ import annotations

import base64
import json
import re
import statistics
from pathlib import Path

import pytest

from fms.scenario import load_scenario, replace_in
from fms_bench.cli import main
from fms_bench.runner import RunSpec, execute
from fms_bench.workspace import to_json, write_atomic
from reports import ReportError, build_report
from reports.stats import paired_difference, t_interval

ROOT = Path(__file__).resolve().parents[2]
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Run files of fcfs and nsf x 3 seeds, plus one failed run, written by the runner."""
    out = tmp_path_factory.mktemp("report") / "sweep"
    # 150 s windows: 12 per run, so the learning curves are smoothed over 3 of them.
    scenario = replace_in(load_scenario("paper-slow"), **{"metrics.window_s": 150.0})
    for dispatcher in ("fcfs", "nsf"):
        for seed in (1, 2, 3):
            spec = RunSpec(scenario=scenario, dispatcher=dispatcher, seed=seed, horizon_s=1800)
            assert execute(spec, out)["status"] == "ok"
    broken = out / "paper-slow" / "boom-v0" / "seed-1"
    write_atomic(
        broken / "error.json",
        to_json(
            {
                "scenario": "paper-slow",
                "dispatcher": "boom-v0",
                "seed": 1,
                "type": "RuntimeError",
                "message": "boom <now>",
                "traceback": "Traceback ...",
            }
        ),
    )
    return out


@pytest.fixture(scope="module")
def report(sweep: Path) -> Path:
    return build_report([sweep], out=sweep)


def _summaries(sweep: Path, dispatcher: str) -> dict[int, float]:
    values = {}
    for path in (sweep / "paper-slow" / dispatcher).glob("seed-*/summary.json"):
        summary = json.loads(path.read_text())
        values[summary["seed"]] = summary["score"]
    return values


def test_the_html_is_one_self_contained_file(report: Path) -> None:
    page = report.read_text()
    assert page.startswith("<!DOCTYPE html>") and "<style>" in page
    for outside in ("http://", "https://", "<script", "<link", "@import", "url("):
        assert outside not in page
    images = re.findall(r'src="([^"]+)"', page)
    assert len(images) == 4  # smoothed learning curves, the raw ones, Welch, plant
    for image in images:
        assert image.startswith("data:image/png;base64,")
        assert base64.b64decode(image.split(",", 1)[1]).startswith(PNG)


def test_the_markdown_links_the_figures(report: Path) -> None:
    text = report.with_suffix(".md").read_text()
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", text)
    assert links == [
        "figures/paper-slow-learning-curves.png",
        "figures/paper-slow-welch.png",
        "figures/paper-slow-plant.png",
    ]
    raw = "figures/paper-slow-learning-curves-raw.png"
    assert f"Raw windows (unsmoothed, 12 per run): [{raw}]({raw})" in text
    for link in [*links, raw]:
        assert (report.parent / link).read_bytes().startswith(PNG)


def test_learning_curves_are_smoothed_and_the_raw_windows_shown_on_request(report: Path) -> None:
    page = report.read_text()
    caption = (
        "Learning curves: each seed&#x27;s throughput as a rolling mean over 3 consecutive "
        "time-series windows (450 s of simulated time) centred on each point"
    )
    assert caption in page
    smoothed = page.index('alt="paper-slow-learning-curves"')
    folded = page.index("<details><summary>Raw windows (unsmoothed, 12 per run)</summary>")
    raw = page.index('alt="paper-slow-learning-curves-raw"')
    assert smoothed < folded < raw < page.index("</details>", raw)
    assert "Learning curves, raw: throughput per time-series window" in page


def test_a_short_run_has_its_raw_curves_only(tmp_path: Path) -> None:
    scenario = load_scenario("paper-slow")  # 600 s windows: 3 in 1,800 s, too few to smooth
    spec = RunSpec(scenario=scenario, dispatcher="nsf", seed=1, horizon_s=1800)
    assert execute(spec, tmp_path)["status"] == "ok"
    text = build_report([tmp_path], out=tmp_path).with_suffix(".md").read_text()
    assert "![paper-slow-learning-curves](figures/paper-slow-learning-curves.png)" in text
    assert "Learning curves, raw: throughput per time-series window" in text
    assert "Raw windows" not in text and "rolling mean" not in text


def test_the_table_shows_means_intervals_and_paired_differences(sweep: Path, report: Path) -> None:
    text = report.with_suffix(".md").read_text()
    fcfs, nsf = _summaries(sweep, "fcfs-v0"), _summaries(sweep, "nsf-v0")
    rows = {line.split(" | ")[0].strip("| ★⚠"): line for line in text.splitlines() if "-v0" in line}
    mean = t_interval(list(nsf.values()))
    assert f"| {mean.mean:.3f} [{mean.low:.3f}, {mean.high:.3f}] |" in rows["nsf-v0"]
    diff = paired_difference(fcfs, nsf)
    assert f"{diff.mean:+.3f} [{diff.low:+.3f}, {diff.high:+.3f}]" in rows["fcfs-v0"]
    assert "(baseline)" in rows["nsf-v0"]
    best = max(("fcfs-v0", "nsf-v0"), key=lambda d: statistics.mean(_summaries(sweep, d).values()))
    assert f"| {best} ★" in text
    assert "Δ score vs nsf-v0" in text


def test_failures_and_provenance_are_shown(report: Path) -> None:
    page = report.read_text()
    assert "Failed runs" in page and "RuntimeError: boom &lt;now&gt;" in page
    for field in ("git commit", "Command lines", "fms-bench 0.1", "Scenario file: paper-slow"):
        assert field in page
    assert "primitive_mean_s = 2.0" in page  # the resolved scenario TOML


def test_the_cli_report_takes_a_baseline_and_an_out(
    sweep: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "elsewhere"
    assert main(["report", str(sweep), "--baseline", "fcfs", "--out", str(out)]) == 0
    assert "Δ score vs fcfs-v0" in (out / "report.md").read_text()
    assert str(out / "report.html") in capsys.readouterr().out
    # Into the report's own folder: the sweep's report was built through the API, unrecorded.
    assert main(["report", str(sweep), "--baseline", "hqf", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--baseline 'hqf': no runs of that dispatcher" in err and "nsf-v0" in err
    assert main(["report", str(tmp_path / "nothing-here")]) == 2
    assert "no such directory" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ReportError, match="no run files"):
        build_report([empty], out=empty)


def test_a_run_file_without_its_identity_is_left_out(tmp_path: Path) -> None:
    from reports import ReportError
    from reports.runs import load_runs

    run = tmp_path / "paper" / "nsf-v0" / "seed-1"
    run.mkdir(parents=True)
    (run / "summary.json").write_text('{"scenario": "paper", "dispatcher": "nsf-v0"}')
    with (
        pytest.warns(UserWarning, match="without scenario, dispatcher and seed"),
        pytest.raises(ReportError, match="no run"),
    ):
        load_runs([tmp_path])


def test_no_report_carries_a_path_of_the_machine(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A user's scenario with its own layout file, a sweep written to an absolute --out, a
    # failed run beside the finished one, and the report rebuilt into another folder.
    layout = tmp_path / "plants" / "my-layout.toml"
    layout.parent.mkdir()
    layout.write_text((ROOT / "fms" / "data" / "paper-layout.toml").read_text())
    scenario = tmp_path / "plants" / "mine.toml"
    scenario.write_text('extends = "paper"\nname = "mine"\nlayout = "my-layout.toml"\n')
    out = tmp_path / "sweep"
    command = ["run", "--scenario", str(scenario), "--dispatcher", "nsf", "--seed", "1"]
    assert main([*command, "--horizon", "300", "--workers", "1", "--quiet", "--out", str(out)]) == 0
    write_atomic(
        out / "mine" / "boom-v0" / "seed-1" / "error.json",
        to_json({"scenario": "mine", "dispatcher": "boom-v0", "seed": 1, "message": "boom"}),
    )
    assert main(["report", str(out)]) == 0  # into the sweep
    assert main(["report", str(out), f"--out={tmp_path / 'elsewhere'}"]) == 0
    capsys.readouterr()
    for folder, where in ((out, "from this folder;"), (tmp_path / "elsewhere", "from sweep;")):
        for page in (folder / "report.html", folder / "report.md"):
            text = page.read_text()
            assert str(tmp_path) not in text and str(tmp_path.parent) not in text, page
            assert where in text
    text = (out / "report.md").read_text()
    assert "--scenario mine.toml --dispatcher nsf --seed 1 --horizon 300" in text
    assert "--quiet --out . |" in text
    assert "| mine/boom-v0/seed-1/error.json |" in text
    assert 'layout = "my-layout.toml"' in text
    elsewhere = (tmp_path / "elsewhere" / "report.md").read_text()
    assert "--quiet --out sweep |" in elsewhere and "| error.json |" in elsewhere
