"""``fms-bench report``: the comparison report built from the run files of sweep folders."""

from __future__ import annotations

import argparse

from fms_bench.cli.checks import check_writable
from fms_bench.cli.errors import UsageError
from fms_bench.cli.owned import REPORT_FILES, Writes
from reports import ReportError, build_report


def command_report(args: argparse.Namespace) -> int:
    """Write ``report.html`` and ``report.md`` from the runs under ``args.dirs`` into
    ``--out`` (default: the first folder)."""
    for directory in args.dirs:
        if not directory.is_dir():
            raise UsageError(f"{directory}: no such directory")
    out = args.out or args.dirs[0]
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    writes = Writes(out, None)
    writes.add(REPORT_FILES)
    writes.check(args)
    check_writable(out, "--out" if args.out else "report folder (the first DIR; give --out)")
    writes.claim()
    try:
        path = build_report(args.dirs, out=out, baseline=args.baseline)
    except ReportError:
        writes.release()  # refused before writing: no runs, or no such baseline
        raise
    print(f"report: {path}")
    print(f"        {path.with_suffix('.md')}")
    return 0
