"""The command line's argument types and the option groups several commands share.

A type refuses a bad value while the command line is parsed (argparse's one line and exit
code 2); a group adds the same options, with the same help, to every command that has them.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from fms.streams import MAX_SEED
from fms_bench.ownership import OVERWRITE

MAX_HORIZON = 1e9
"""The longest horizon a run may have, in seconds or steps: 31 simulated years of the plant,
hours of wall time on any testbed. Beyond it a run would seem to hang for ever."""


def positive_float(text: str) -> float:
    """A number above 0 and at most ``MAX_HORIZON`` (a horizon, in seconds or steps)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive (got {text})")
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite (got {text})")
    if value > MAX_HORIZON:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_HORIZON:g} (got {text})")
    return value


def seed(text: str) -> int:
    """A seed: an integer from 0 to ``MAX_SEED``."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {text})")
    if value > MAX_SEED:  # the runs would finish and the report then fail on it
        raise argparse.ArgumentTypeError(f"must be <= {MAX_SEED} (2**63 - 1) (got {text})")
    return value


def count(text: str) -> int:
    """A count of seeds or workers: an integer from 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (got {text})")
    return value


def what_arguments(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """Scenarios, dispatchers, seeds, horizon of a sweep."""
    what = parser.add_argument_group("what to run")
    what.add_argument(
        "--scenario",
        action="append",
        metavar="NAME|FILE",
        help="built-in scenario or a TOML file; repeatable (default: paper; a run with no "
        "--dispatcher: paper and paper-fleet)",
    )
    what.add_argument(
        "--dispatcher",
        action="append",
        metavar="ID",
        help="dispatcher id or name; repeatable (default: every industrial rule)",
    )
    what.add_argument(
        "--seed", action="append", type=seed, metavar="N", help="seed; repeatable (default: 1)"
    )
    what.add_argument(
        "--seeds",
        type=count,
        metavar="N",
        help="seeds 1..N (common random numbers: seed i is replication i of every dispatcher)",
    )
    what.add_argument(
        "--horizon",
        type=positive_float,
        default=None,
        metavar="SECONDS",
        help="per run: simulated seconds on the plant, steps on the taxi and the trash task "
        f"(default: 20000; 200000 steps on the trash task; at most {MAX_HORIZON:g})",
    )
    what.add_argument(
        "--debug", action="store_true", help="check the plant's invariants after every event"
    )
    return what


def where_arguments(
    parser: argparse.ArgumentParser, out_default: str = "runs/<timestamp>"
) -> argparse._ArgumentGroup:
    """Output directory, resume, executor and workers of a sweep."""
    where = parser.add_argument_group("where and how")
    where.add_argument(
        "--out", type=Path, metavar="DIR", help=f"output directory (default: {out_default})"
    )
    where.add_argument(
        "--resume",
        action="store_true",
        help="complete the sweep in --out: skip finished runs, rerun failed or missing ones",
    )
    overwrite_argument(where)
    where.add_argument(
        "--workers",
        type=count,
        metavar="N",
        help="runs at once (default: the machine's cores); local with 1: in this process",
    )
    where.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="local process pool (default) or Dask distributed (pip install "
        "'fms-bench[distributed]')",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="with --executor dask: a running scheduler (default: start a LocalCluster)",
    )
    where.add_argument(
        "--quiet", action="store_true", help="no progress bar and no line per run on stderr"
    )
    return where


OVERWRITE_HELP = (
    "replace files at the paths this command writes that fms-bench did not write (a report, "
    "a leaderboard, a policy or GIF file of yours); without it they are refused, before any "
    "run. A finished run is never replaced, nor a folder another command made"
)


def overwrite_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--overwrite``, the one option of every command that lets it replace a file it does
    not own (see :mod:`fms_bench.ownership`)."""
    parser.add_argument(OVERWRITE, action="store_true", help=OVERWRITE_HELP)


def setting_arguments(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """The dispatchers' settings: ``--set`` and ``--config``."""
    learn = parser.add_argument_group("dispatcher settings and policies")
    learn.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="[NAME:]KEY=VALUE",
        help="a dispatcher kwarg, VALUE in TOML (--set alpha=0.1 "
        "--set 'epsilon={kind=\"paper\", hold=1000}'); "
        "NAME: limits it to one dispatcher; repeatable",
    )
    learn.add_argument(
        "--config",
        action="append",
        default=[],
        type=Path,
        metavar="FILE",
        help="TOML file of [dispatcher] tables whose keys become its kwargs; repeatable",
    )
    return learn


def report_arguments(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """The report written at the end of a sweep."""
    report = parser.add_argument_group("report")
    report.add_argument(
        "--no-report", action="store_true", help="do not write the report at the end"
    )
    report.add_argument(
        "--baseline",
        metavar="NAME",
        help="dispatcher the others are compared with, pairwise over common seeds "
        "(default: nsf if present, else the first dispatcher)",
    )

    return report
