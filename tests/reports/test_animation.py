"""Tests for reports.animation: which state each frame shows, GIFs that decode with the
expected frames, and the window and rate checks."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import dispatchers
from fms.layout import Layout, load_layout
from fms.run import simulate
from fms.scenario import load_scenario
from fms.trace import Trace
from reports import animation
from reports.animation import AnimationError, animate_trace, frames


@pytest.fixture(scope="module")
def trace(layout: Layout) -> Trace:
    scenario = load_scenario("paper-slow")
    result = simulate(
        scenario, dispatchers.make("nsf"), seed=1, horizon_s=400, layout=layout, trace=True
    )
    assert result.trace is not None
    return result.trace


def test_frames_step_through_the_window(trace: Trace) -> None:
    shown = frames(trace, start_s=100.0, end_s=110.0, step_s=2.0)
    assert shown.time_s.tolist() == [100.0, 102.0, 104.0, 106.0, 108.0]
    assert len(frames(trace, start_s=100.0, end_s=110.5, step_s=2.0)) == 6
    assert len(frames(trace)) == animation.DEFAULT_FRAMES
    assert len(frames(trace, start_s=390.0)) == 10  # the default window stops at the horizon


def test_each_frame_shows_the_row_in_force_at_its_time(trace: Trace) -> None:
    shown = frames(trace, start_s=0.0, end_s=400.0, step_s=7.0)
    for k, t in enumerate(shown.time_s.tolist()):
        agv = int(np.searchsorted(trace.agv_time_s, t, side="right")) - 1
        levels = int(np.searchsorted(trace.levels_time_s, t, side="right")) - 1
        assert shown.agv_location[k].tolist() == trace.agv_location[agv].tolist()
        assert shown.agv_load[k].tolist() == trace.agv_load[agv].tolist()
        assert shown.input_buffer[k].tolist() == trace.input_buffer[levels].tolist()
        assert int(shown.warehouse[k]) == int(trace.warehouse[levels].sum())
        assert int(shown.delivered[k]) == int(trace.delivered[levels])
    assert np.all(np.diff(shown.delivered) >= 0) and shown.delivered[-1] > 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"start_s": 50.0, "end_s": 50.0}, r"--start \(50 s\) must be before --end \(50 s\)"),
        ({"start_s": 60.0, "end_s": 10.0}, r"--start \(60 s\) must be before --end \(10 s\)"),
        ({"start_s": -1.0}, "--start -1 is outside the run, which covers 0 to 400 s"),
        ({"start_s": 400.0}, "--start 400 is outside the run, which covers 0 to 400 s"),
        ({"end_s": 401.0}, r"--end 401 is after the run's horizon \(400 s\)"),
        ({"step_s": 0.0}, r"the step between frames must be positive \(got 0 s\)"),
        (
            {"end_s": 400.0, "step_s": 0.01},
            "0 to 400 s every 0.01 s is 40,000 frames, more than 10,000; take a larger --step",
        ),
    ],
)
def test_windows_out_of_range_are_refused(
    trace: Trace, kwargs: dict[str, float], message: str
) -> None:
    with pytest.raises(AnimationError, match=message):
        frames(trace, **kwargs)


def test_the_gif_decodes_with_one_frame_per_step(
    trace: Trace, layout: Layout, tmp_path: Path
) -> None:
    out = tmp_path / "a.gif"
    written = animate_trace(
        trace, layout, out, start_s=200, end_s=212, step_s=1.5, fps=5, mp4=False
    )
    assert written == [out]
    with Image.open(out) as image:
        assert image.format == "GIF"
        assert image.n_frames == 8
        assert image.info["duration"] == 200  # ms per frame at 5 fps
        assert image.size == (460, 316)
        first = np.asarray(image.convert("RGB"))
        image.seek(7)
        last = np.asarray(image.convert("RGB"))
    assert not np.array_equal(first, last)  # the clock at least has moved


def test_rate_and_mp4_without_ffmpeg_are_refused(
    trace: Trace, layout: Layout, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(AnimationError, match=r"--fps must be a positive number .* \(got 0\)"):
        animate_trace(trace, layout, tmp_path / "a.gif", fps=0)
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    with pytest.raises(AnimationError, match="an MP4 needs ffmpeg on the PATH"):
        animate_trace(trace, layout, tmp_path / "a.gif", mp4=True)
    written = animate_trace(trace, layout, tmp_path / "b.gif", end_s=2.0)
    assert written == [tmp_path / "b.gif"]  # no ffmpeg: the GIF only
    assert not (tmp_path / "b.mp4").exists()


def test_another_plants_layout_is_refused(trace: Trace, tmp_path: Path) -> None:
    three = load_layout("paper")
    fake = Trace(**{**trace.__dict__, "meta": {**trace.meta, "n_types": 3}})
    with pytest.raises(AnimationError, match="the trace has 3 part types, the layout 4"):
        animate_trace(fake, three, tmp_path / "a.gif")


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not on the PATH")
def test_an_mp4_is_written_beside_the_gif_with_ffmpeg(
    trace: Trace, layout: Layout, tmp_path: Path
) -> None:
    written = animate_trace(trace, layout, tmp_path / "a.gif", end_s=3.0)
    assert written == [tmp_path / "a.gif", tmp_path / "a.mp4"]
    assert (tmp_path / "a.mp4").stat().st_size > 0
    if shutil.which("ffprobe") is not None:
        probe = subprocess.run(
            [
                "ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                "-show_entries", "stream=nb_read_frames,r_frame_rate", "-of", "csv=p=0",
                str(tmp_path / "a.mp4"),
            ],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        assert probe.stdout.strip() == "10/1,3"
