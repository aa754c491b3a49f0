"""Running a command's runs as one sweep: the provenance they record, the progress lines,
the table of results, the report at the end and the exit code."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from fms_bench.cli.checks import check_writable, refuse_changed_runs, warn_warmup
from fms_bench.cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, os_error
from fms_bench.cli.owned import Writes
from fms_bench.cli.table import format_table
from fms_bench.executors import make_executor
from fms_bench.runner import RunContext, RunSpec
from fms_bench.sweep import RESULTS, is_complete, run_sweep
from fms_bench.workspace import git_commit, write_atomic
from reports import ReportError, build_report


def run_context(args: argparse.Namespace, command_line: Sequence[str]) -> RunContext:
    """What every run of the command records of how it was run: ``command_line`` (the
    program's name first), the executor asked for, the workers and the git commit."""
    return RunContext(
        command_line=tuple(command_line),
        executor=args.executor,
        workers=args.workers or os.cpu_count() or 1,
        scheduler=args.scheduler,
        git_commit=git_commit(),
    )


def execute(
    args: argparse.Namespace,
    specs: Sequence[RunSpec],
    out: Path,
    context: RunContext,
    records: Mapping[str, str] | None = None,
) -> int:
    """Run ``specs`` into ``out`` as a sweep, print the table, write the report.

    ``context`` is the provenance the specs were made with; the runs record it with the
    executor and workers that run them. ``records`` are files (name -> text) written into
    ``out`` once every check has passed, before the runs (``evaluate``'s protocol.json).
    """
    records = records or {}
    if args.resume:
        refuse_changed_runs(specs, out)
    todo = [spec for spec in specs if not (args.resume and is_complete(spec, out))]
    writes = Writes(out, args.command)
    writes.add(records)
    writes.sweep(out, specs, todo, report=not args.no_report)
    writes.check(args)
    workers = args.workers or os.cpu_count() or 1
    # Connected before anything is written: a scheduler that cannot be reached leaves nothing.
    executor = make_executor(
        args.executor, workers=workers, n_jobs=max(1, len(todo)), scheduler=args.scheduler
    )
    try:
        check_writable(out, "--out")
        writes.claim()
        for name, text in records.items():
            write_atomic(out / name, text)
    except BaseException:
        executor.close()
        raise
    for scenario, horizon_s in {(spec.scenario, spec.horizon_s) for spec in specs}:
        warn_warmup(scenario, horizon_s)
    # The provenance names what runs them, not what was asked: local x1 runs in process.
    context = dataclasses.replace(context, executor=executor.kind, workers=executor.workers)
    specs = [dataclasses.replace(spec, context=context) for spec in specs]
    skipped = len(specs) - len(todo)
    if not args.quiet:
        print(
            f"fms-bench: {len(specs)} run(s) into {out}: {len(todo)} to run"
            + (f", {skipped} already complete" if skipped else "")
            + (f" on {executor.kind} x{executor.workers}" if todo else ""),
            file=sys.stderr,
        )
    start = time.perf_counter()
    result = run_sweep(
        specs,
        out,
        executor,
        resume=args.resume,
        bar=sys.stderr.isatty() and not args.quiet,
        quiet=args.quiet,
    )
    if result.interrupted:
        finished = len(result.ran)
        print(
            f"fms-bench: interrupted: {finished} run(s) finished and kept, the runs in flight "
            f"are lost; {out / RESULTS} lists what finished. Rerun with --resume to complete.",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    ours = {spec.directory(out).resolve() for spec in specs}
    rows = [row for row in result.rows if row_dir(out, row).resolve() in ours]
    print(format_table(rows))
    if any(row.get("throughput_per_min") is not None for row in rows):
        print(
            "score: the demanded mix per minute (or the flow time); unserved: part types left "
            "underserved; thr/min: every delivery, against the ceiling whatever the mix "
            "(docs/model.md sections 7.2 and 8)"
        )
    print(
        f"{len(result.ran)} run(s) in {time.perf_counter() - start:.1f} s"
        + (f" ({skipped} already complete)" if skipped else "")
        + f"; results: {out / RESULTS}"
    )
    if not args.no_report:
        try:
            path = build_report([out], out=out, baseline=args.baseline)
        except ReportError as error:
            print(f"fms-bench: report not written: {error}", file=sys.stderr)
        except OSError as error:  # the runs are written and kept; only the report is lost
            print(f"fms-bench: report not written: {os_error(error)}", file=sys.stderr)
        else:
            print(f"report: {path}")
    if result.failed:
        names = "; ".join(f"{name} ({error})" for name, error in result.failed)
        print(
            f"fms-bench: {len(result.failed)} run(s) failed: {names}. Each failed run's "
            "directory has error.json with the traceback (a run whose policy was not saved "
            "keeps its results; summary.json has the save error).",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


def row_dir(out: Path, row: dict[str, Any]) -> Path:
    """The run directory of a results row."""
    return out / str(row["scenario"]) / str(row["dispatcher"]) / f"seed-{row['seed']}"
