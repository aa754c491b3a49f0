"""``fms-bench animate``: an animated GIF (and MP4 with ffmpeg) of a traced run."""

from __future__ import annotations

import argparse


def command_animate(args: argparse.Namespace) -> int:
    """Draw the window asked for of the run in ``args.run_dir``, recorded with ``--trace``."""
    # Imported here: only this command draws frames.
    from reports.animation import animate_run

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
