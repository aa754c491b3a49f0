"""The ``fms-bench`` command line: ``list``, ``run``, ``train``, ``evaluate``, ``suite``,
``report``, ``reproduce``, ``animate``, ``bench``, ``bench-sweep``.

A user's mistake (unknown scenario or dispatcher, bad TOML, bad value, a setting a dispatcher
does not take) gets one line on stderr and exit code 2, before any run starts; runs already
finished keep their files. A run that fails is recorded and the sweep goes on; the command
then exits 1, naming the failed runs.

The package, one job a module:

* this module: :func:`main`, which parses, calls the command and turns a
  :class:`~user_errors.UserError` (every user's mistake, from any package) into its line;
* ``parser``: the argument parser, every command and its options; ``arguments``: the argument
  types and the option groups several commands share;
* ``checks``: the checks of a parsed command line, before any run;
* ``execute``: a command's runs as one sweep, its provenance, table, report and exit code;
  ``table``: the table of results it prints; ``errors``: the exit codes and ``UsageError``;
* ``commands/<name>.py``: one module per command (``bench`` holds ``bench`` and
  ``bench-sweep``). What ``evaluate`` and ``suite`` run is planned outside the command line,
  in :mod:`fms_bench.evaluation` and :mod:`fms_bench.suite`.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Sequence
from typing import TextIO

from fms_bench.cli.commands.animate import command_animate
from fms_bench.cli.commands.bench import command_bench, command_bench_sweep
from fms_bench.cli.commands.evaluate import command_evaluate
from fms_bench.cli.commands.list import command_list
from fms_bench.cli.commands.report import command_report
from fms_bench.cli.commands.reproduce import command_reproduce
from fms_bench.cli.commands.run import command_run
from fms_bench.cli.commands.suite import command_suite
from fms_bench.cli.commands.train import command_train
from fms_bench.cli.errors import EXIT_INTERRUPTED, EXIT_USAGE, os_error
from fms_bench.cli.parser import build_parser
from user_errors import UserError

__all__ = ["main"]

PROGRAM = "fms-bench"
"""The program's name, first in the command line the runs record."""


def _one_line_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """A warning as the command line words everything it says: one line, no source path."""
    del category, filename, lineno, file, line  # the user needs the message alone
    print(f"fms-bench: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fms-bench`` console script; returns the exit code.

    ``argv`` is the command line after the program's name (default: ``sys.argv[1:]``).
    0: done; 1: some runs failed (named on stderr); 2: a usage error, before any run;
    130: interrupted.
    """
    command_line = (PROGRAM, *(sys.argv[1:] if argv is None else argv))
    args = build_parser().parse_args(argv)
    commands: dict[str, Callable[[], int]] = {
        "list": lambda: command_list(),
        "run": lambda: command_run(args, command_line),
        "train": lambda: command_train(args, command_line),
        "evaluate": lambda: command_evaluate(args, command_line),
        "suite": lambda: command_suite(args, command_line),
        "report": lambda: command_report(args),
        "animate": lambda: command_animate(args),
        "bench": lambda: command_bench(args),
        "bench-sweep": lambda: command_bench_sweep(args),
        "reproduce": lambda: command_reproduce(args, command_line),
    }
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            return commands[args.command]()
    except UserError as error:
        print(f"fms-bench: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:  # a file that cannot be read or written: finished runs are kept
        print(f"fms-bench: error: {os_error(error)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("fms-bench: interrupted; finished runs are kept", file=sys.stderr)
        return EXIT_INTERRUPTED
