"""Watching a run: an animated GIF (and MP4 with ffmpeg) of a traced run's plant.

Each frame is the plant drawn by :func:`fms.drawing.draw_plant` with the AGVs where
the trace has them at the frame's simulated time, their loads, the level of every buffer
(``Load`` shows the parts waiting in the warehouse) and a clock with the deliveries so far.
Frames are ``step_s`` simulated seconds apart from ``start_s`` up to (not including)
``end_s``; an AGV is drawn at the last location it reached.

It reads only run files: the run directory's ``trace.npz`` (``fms.trace``) and
``scenario.toml`` (for the layout).
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fms.layout import Layout, LayoutError, load_layout
from fms.scenario import ScenarioError, load_scenario
from fms.trace import TRACE_FILE, Trace, TraceError, load_trace
from user_errors import UserError

__all__ = [
    "ANIMATION_FILE",
    "DEFAULT_FRAMES",
    "MAX_FRAMES",
    "AnimationError",
    "Frames",
    "animate_run",
    "animate_trace",
    "frames",
]

ANIMATION_FILE = "animation.gif"
"""The GIF's default name in the run directory."""

DEFAULT_FRAMES = 60
"""Frames of the default window: the first minute of simulated time at one frame a second."""

MAX_FRAMES = 10_000
"""The most frames one animation may have (at about 0.1 s a frame, some 20 minutes' work)."""

_DPI = 72
_SIZE_IN = (6.4, 4.4)


class AnimationError(UserError, ValueError):
    """A request that cannot be animated: no trace, or a window or rate out of range."""


@dataclass(frozen=True)
class Frames:
    """What each frame shows, as arrays with one entry per frame.

    Attributes:
        time_s: (F,) the frame's simulated time.
        agv_location: (F, n_agvs) layout node index of each AGV.
        agv_load: (F, n_agvs) load status of each AGV.
        warehouse: (F,) parts waiting in the warehouse, all types.
        input_buffer: (F, n) parts in Di.
        output_buffer: (F, n) assemblies at Pi.
        delivered: (F,) assemblies unloaded so far.
    """

    time_s: np.ndarray
    agv_location: np.ndarray
    agv_load: np.ndarray
    warehouse: np.ndarray
    input_buffer: np.ndarray
    output_buffer: np.ndarray
    delivered: np.ndarray

    def __len__(self) -> int:
        return len(self.time_s)


def frames(
    trace: Trace, *, start_s: float = 0.0, end_s: float | None = None, step_s: float = 1.0
) -> Frames:
    """The state at ``start_s``, ``start_s + step_s``, ... before ``end_s``.

    Args:
        trace: a run's trace.
        start_s: simulated time of the first frame, in [0, horizon).
        end_s: the window's end, after ``start_s`` and at most the horizon (default:
            ``DEFAULT_FRAMES`` steps after ``start_s``, or the horizon if sooner).
        step_s: simulated seconds between frames, positive.

    Raises:
        AnimationError: the window or the step is out of range.
    """
    horizon = trace.horizon_s
    if not (math.isfinite(step_s) and step_s > 0):
        raise AnimationError(f"the step between frames must be positive (got {step_s:g} s)")
    if not (math.isfinite(start_s) and 0 <= start_s < horizon):
        raise AnimationError(
            f"--start {start_s:g} is outside the run, which covers 0 to {horizon:g} s"
        )
    if end_s is None:
        end_s = min(start_s + DEFAULT_FRAMES * step_s, horizon)
    if not end_s > start_s:
        raise AnimationError(f"--start ({start_s:g} s) must be before --end ({end_s:g} s)")
    if end_s > horizon:
        raise AnimationError(f"--end {end_s:g} is after the run's horizon ({horizon:g} s)")
    # Frame k at start + k * step for every such time before the end (a whole number of
    # steps, computed without accumulating rounding errors).
    count = max(1, math.ceil((end_s - start_s) / step_s - 1e-9))
    if count > MAX_FRAMES:
        raise AnimationError(
            f"{start_s:g} to {end_s:g} s every {step_s:g} s is {count:,} frames, more than "
            f"{MAX_FRAMES:,}; take a larger --step or a shorter window"
        )
    times = start_s + step_s * np.arange(count, dtype=np.float64)
    agv = _rows(trace.agv_time_s, times)
    levels = _rows(trace.levels_time_s, times)
    return Frames(
        time_s=times,
        agv_location=trace.agv_location[agv],
        agv_load=trace.agv_load[agv],
        warehouse=trace.warehouse[levels].sum(axis=1),
        input_buffer=trace.input_buffer[levels],
        output_buffer=trace.output_buffer[levels],
        delivered=trace.delivered[levels],
    )


def _rows(row_times: np.ndarray, times: np.ndarray) -> np.ndarray:
    """For each time, the row in force then: the last row at or before it."""
    return np.maximum(np.searchsorted(row_times, times, side="right") - 1, 0)


def _clock(t: float, delivered: int) -> str:
    rate = 60.0 * delivered / t if t > 0 else 0.0
    return f"t = {t:,.1f} s    delivered {delivered}    {rate:.2f} assemblies/min since 0 s"


def animate_trace(
    trace: Trace,
    layout: Layout,
    out: Path,
    *,
    start_s: float = 0.0,
    end_s: float | None = None,
    step_s: float = 1.0,
    fps: int = 10,
    dpi: int = _DPI,
    mp4: bool | None = None,
) -> list[Path]:
    """Write the animation of ``trace`` on ``layout`` to ``out`` (a GIF), and an MP4 beside it.

    Args:
        trace: a run's trace.
        layout: the run's layout.
        out: the GIF's path; the MP4 goes to the same path with the suffix ``.mp4``.
        start_s: simulated time of the first frame.
        end_s: the window's end (see :func:`frames`).
        step_s: simulated seconds between frames.
        fps: frames per second of the animation, a positive integer.
        dpi: resolution of the frames.
        mp4: also write the MP4 (default: when ``ffmpeg`` is on the PATH).

    Returns:
        The files written, the GIF first.

    Raises:
        AnimationError: the window, step or rate is out of range, or ``mp4`` was asked for
            without ffmpeg.
    """
    if fps <= 0:
        raise AnimationError(f"--fps must be a positive number of frames per second (got {fps})")
    if trace.meta.get("n_types") != layout.n_types:
        raise AnimationError(
            f"the trace has {trace.meta.get('n_types')} part types, the layout "
            f"{layout.n_types}: not this run's layout"
        )
    shown = frames(trace, start_s=start_s, end_s=end_s, step_s=step_s)
    ffmpeg = shutil.which("ffmpeg")
    if mp4 and ffmpeg is None:
        raise AnimationError("an MP4 needs ffmpeg on the PATH")
    if mp4 is None:
        mp4 = ffmpeg is not None

    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
    from matplotlib.figure import Figure

    from fms.drawing import draw_plant

    n = layout.n_types
    names = [f"D{i + 1}" for i in range(n)] + [f"P{i + 1}" for i in range(n)]
    fig = Figure(figsize=_SIZE_IN, dpi=dpi)
    ax = fig.add_axes((0.0, 0.0, 1.0, 0.93))

    def draw(k: int) -> None:
        ax.clear()
        levels = [*shown.input_buffer[k].tolist(), *shown.output_buffer[k].tolist()]
        buffers = dict(zip(names, levels, strict=True))
        buffers["Load"] = int(shown.warehouse[k])
        agvs = list(zip(shown.agv_location[k].tolist(), shown.agv_load[k].tolist(), strict=True))
        draw_plant(ax, layout, agvs=agvs, buffers=buffers, colorbar=False)
        ax.set_title(_clock(float(shown.time_s[k]), int(shown.delivered[k])), fontsize=8)

    animation = FuncAnimation(fig, draw, frames=len(shown), repeat=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    written = [out]
    animation.save(str(out), writer=PillowWriter(fps=fps), dpi=dpi)
    if mp4:
        video = out.with_suffix(".mp4")
        animation.save(str(video), writer=FFMpegWriter(fps=fps), dpi=dpi)
        written.append(video)
    return written


def run_layout(run_dir: Path) -> Layout:
    """The layout of the run in ``run_dir``, from its ``scenario.toml``.

    Raises:
        AnimationError: no readable scenario or layout.
    """
    path = run_dir / "scenario.toml"
    if not path.exists():
        raise AnimationError(f"{run_dir}: no scenario.toml, not a run directory")
    try:
        return load_layout(load_scenario(path).layout)
    except (ScenarioError, LayoutError) as error:
        raise AnimationError(f"{path}: {error}") from None


def _testbed_of_run(run_dir: Path) -> str | None:
    """The testbed a run's ``summary.json`` names (None if it names none or cannot be read)."""
    try:
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    testbed = summary.get("testbed") if isinstance(summary, dict) else None
    return str(testbed) if testbed is not None else None


def load_run_trace(run_dir: Path) -> Trace:
    """The trace in ``run_dir``.

    Raises:
        AnimationError: ``run_dir`` is no directory, holds no trace, or an unreadable one.
    """
    if not run_dir.is_dir():
        raise AnimationError(f"{run_dir}: no such run directory")
    path = run_dir / TRACE_FILE
    if not path.exists():
        testbed = _testbed_of_run(run_dir)
        if testbed not in (None, "plant", "fms"):  # "fms": the plant, in older runs
            raise AnimationError(
                f"{run_dir}: a {testbed} run; only the plant's runs are traced and animated"
            )
        raise AnimationError(
            f"{run_dir}: no {TRACE_FILE}; record one with fms-bench run ... --trace"
        )
    try:
        return load_trace(path)
    except TraceError as error:
        raise AnimationError(str(error)) from None


def animate_run(
    run_dir: Path,
    *,
    out: Path | None = None,
    start_s: float = 0.0,
    end_s: float | None = None,
    step_s: float = 1.0,
    fps: int = 10,
    dpi: int = _DPI,
    mp4: bool | None = None,
) -> list[Path]:
    """Animate the traced run in ``run_dir``; see :func:`animate_trace` for the arguments.

    ``out`` defaults to ``run_dir / ANIMATION_FILE`` and must end in ``.gif``.

    Raises:
        AnimationError: no trace, an unreadable one, or arguments out of range.
    """
    if fps <= 0:
        raise AnimationError(f"--fps must be a positive number of frames per second (got {fps})")
    trace = load_run_trace(run_dir)
    layout = run_layout(run_dir)
    target = out if out is not None else run_dir / ANIMATION_FILE
    if target.suffix.lower() != ".gif":
        raise AnimationError(f"--out {target}: the animation is a GIF, name it *.gif")
    return animate_trace(
        trace,
        layout,
        target,
        start_s=start_s,
        end_s=end_s,
        step_s=step_s,
        fps=fps,
        dpi=dpi,
        mp4=mp4,
    )
