"""``fms-bench animate``: an animated GIF (and MP4 with ffmpeg) of a traced run."""

from __future__ import annotations

import argparse
import shutil

from fms_bench.ownership import refuse_unowned


def command_animate(args: argparse.Namespace) -> int:
    """Draw the window asked for of the run in ``args.run_dir``, recorded with ``--trace``."""
    # Imported here: only this command draws frames.
    from reports.animation import ANIMATION_FILE, animate_run

    target = args.out if args.out is not None else args.run_dir / ANIMATION_FILE
    # The MP4 is written beside the GIF when ffmpeg is on the PATH, and only then replaced.
    mp4 = [target.with_suffix(".mp4")] if shutil.which("ffmpeg") else []
    # A GIF in a run directory is the run's own; anywhere else an existing file is the user's.
    refuse_unowned([target, *mp4], overwrite=args.overwrite, instead=", or choose another --out")
    written = animate_run(
        args.run_dir,
        out=args.out,
        start_s=args.start,
        end_s=args.end,
        step_s=args.step,
        fps=args.fps,
    )
    for path in written:
        print(f"animation: {path}")
    if len(written) == 1:
        print("(no ffmpeg on the PATH: GIF only)")
    return 0
