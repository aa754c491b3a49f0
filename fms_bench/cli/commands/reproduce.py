"""``fms-bench reproduce``: the paper's experiments re-run, and the reproduction report."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from fms_bench.cli.checks import check_executor, check_writable
from fms_bench.cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, UsageError
from fms_bench.cli.execute import run_context
from fms_bench.cli.owned import Writes
from fms_bench.ownership import refuse_other_command

if TYPE_CHECKING:
    from fms_bench.reproduce import Planned


def _check_owned(args: argparse.Namespace, planned: Sequence[Planned]) -> None:
    """Before any run: refuse a folder another command made, a changed run with ``--resume``
    and any file the reproduction would replace that fms-bench did not write; then claim
    every path in the folder's record."""
    from fms_bench.reproduce import PLAN_FILE, refuse_changed_runs, unique_specs
    from fms_bench.sweep import is_complete

    out: Path = args.out
    refuse_other_command(out, "reproduce")
    by_root = unique_specs(planned)
    if args.resume:
        refuse_changed_runs(by_root, out)
    writes = Writes(out, "reproduce")
    writes.add([PLAN_FILE, "reproduction.html", "reproduction.md", "figures/"])
    for root, specs in by_root.items():
        todo = [spec for spec in specs if not (args.resume and is_complete(spec, out / root))]
        writes.sweep(out / root, specs, todo, report=False)
    writes.check(args)
    check_writable(out, "--out")
    writes.claim()


def command_reproduce(args: argparse.Namespace, command_line: Sequence[str]) -> int:
    """Run the experiments chosen into ``--out`` and write ``reproduction.html`` and
    ``reproduction.md`` there; ``command_line`` goes into the runs' provenance."""
    # Imported here: only this command needs the experiments and the reproduction report.
    from fms_bench.experiments import builtin_experiments, load_experiments, select
    from fms_bench.reproduce import holds_reproduction, plan, reproduce
    from reports.reproduction import write_reproduction

    if args.out is None:
        raise UsageError("reproduce needs --out DIR")
    check_executor(args)
    if not args.resume and holds_reproduction(args.out):
        raise UsageError(
            f"--out {args.out} already holds a reproduction; add --resume to complete it, "
            "or choose another --out"
        )
    definitions = (
        builtin_experiments() if args.experiments is None else load_experiments(args.experiments)
    )
    context = run_context(args, command_line)
    planned = plan(
        select(definitions, args.only),
        quick=args.quick,
        seeds=args.seeds,
        context=context,
    )
    _check_owned(args, planned)
    result = reproduce(
        planned,
        args.out,
        quick=args.quick,
        executor_kind=args.executor,
        workers=args.workers or os.cpu_count() or 1,
        scheduler=args.scheduler,
        resume=args.resume,
        bar=sys.stderr.isatty() and not args.quiet,
        quiet=args.quiet,
        command=context.command_line,
    )
    if result.interrupted:
        print(
            "fms-bench: interrupted: finished runs are kept; rerun with --resume to complete.",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    path = write_reproduction(args.out)
    print(f"{result.ran} run(s), {result.skipped} already complete; reproduction: {path}")
    if result.failed:
        names = "; ".join(f"{name} ({error})" for name, error in result.failed)
        print(f"fms-bench: {len(result.failed)} run(s) failed: {names}", file=sys.stderr)
        return EXIT_FAILED
    return 0
