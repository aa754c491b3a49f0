"""The ``fms-bench`` argument parser: every command, its options and their help.

The options several commands share, and the argument types, are in
:mod:`fms_bench.cli.arguments`; what a command does with its options is in its module under
:mod:`fms_bench.cli.commands`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, NoReturn

from fms_bench.bench import WORKLOADS
from fms_bench.cli.arguments import (
    count,
    overwrite_argument,
    positive_float,
    report_arguments,
    seed,
    setting_arguments,
    what_arguments,
    where_arguments,
)
from fms_bench.protocol import HELD_OUT_START, TRAINED_POLICY
from fms_bench.suite import (
    DEFAULT_HORIZON_S,
    DEFAULT_SEEDS,
    DEFAULT_TRAIN_HORIZON_S,
    LEADERBOARD_MD,
    LEADERBOARD_RUNS,
    QUICK,
)


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, as every other error of the command
    line is: argparse's usage block would bury the line that says what is wrong (``--help``
    shows the usage)."""

    def error(self, message: str) -> NoReturn:
        """Print ``fms-bench: error: <command>: <message>`` and exit with code 2."""
        command = self.prog.removeprefix("fms-bench").strip()
        where = f"{command}: " if command else ""
        help_for = f"fms-bench {command} --help" if command else "fms-bench --help"
        self.exit(2, f"fms-bench: error: {where}{message} (see {help_for})\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every ``fms-bench`` command."""
    parser = OneLineParser(
        prog="fms-bench",
        description="Benchmark AGV dispatchers on a simulated flexible manufacturing system.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    commands.add_parser("list", help="list the built-in scenarios and registered dispatchers")

    run = commands.add_parser(
        "run",
        help="run dispatchers x scenarios x seeds, write the results and the report",
        description="Run every combination of --scenario, --dispatcher and seed; write each "
        "run's files, OUT/results.csv and the report (OUT/report.html).",
    )
    what_arguments(run).add_argument(
        "--trace",
        action="store_true",
        help="record AGV positions, loads and buffer levels at every event into each run's "
        "trace.npz (for fms-bench animate; plant scenarios only)",
    )
    where_arguments(run)
    learn = setting_arguments(run)
    learn.add_argument(
        "--load-policy",
        metavar="FILE",
        help="call the dispatcher's load_policy(FILE) before each run ({run} is replaced "
        "by <scenario>-<dispatcher>-seed<seed>)",
    )
    learn.add_argument(
        "--save-policy",
        metavar="FILE",
        help="call save_policy after each run: FILE with one run; with several, FILE's name "
        "in each run directory, or FILE with {run} replaced",
    )
    learn.add_argument(
        "--eval",
        dest="evaluation",
        action="store_true",
        help="call the dispatcher's set_evaluation(True) before each run (no learning)",
    )
    learn.add_argument(
        "--allow-other-scenario",
        action="store_true",
        help="with --load-policy: accept a policy trained on another scenario (a transfer "
        "study; the runs are marked transfer in summary.json and results.csv)",
    )
    report_arguments(run)
    _protocol_parsers(commands)
    _suite_parser(commands)

    rep = commands.add_parser(
        "report",
        help="write report.html, report.md and figures from run directories",
        description="Build the comparison report from the run files under each DIR.",
    )
    rep.add_argument("dirs", nargs="+", type=Path, metavar="DIR", help="sweep output directory")
    rep.add_argument(
        "--baseline",
        metavar="NAME",
        help="dispatcher the others are compared with (default: nsf if present, else the first)",
    )
    rep.add_argument(
        "--out", type=Path, metavar="DIR", help="report folder (default: the first DIR)"
    )
    overwrite_argument(rep)

    animate = commands.add_parser(
        "animate",
        help="write an animated GIF (and MP4 with ffmpeg) of a traced run",
        description="Draw the plant of a run recorded with fms-bench run --trace, with its AGVs, "
        "their loads, the buffer levels and the deliveries, one frame every --step simulated s.",
    )
    animate.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a traced run directory")
    animate.add_argument(
        "--start", type=float, default=0.0, metavar="S", help="first frame's time (default 0)"
    )
    animate.add_argument(
        "--end",
        type=float,
        metavar="S",
        help="the window's end (default: 60 steps after --start, or the horizon)",
    )
    animate.add_argument(
        "--step", type=float, default=1.0, metavar="S", help="simulated s per frame (default 1)"
    )
    animate.add_argument(
        "--fps", type=int, default=10, metavar="N", help="frames per second (default 10)"
    )
    animate.add_argument(
        "--out", type=Path, metavar="FILE", help="the GIF (default: RUN_DIR/animation.gif)"
    )
    overwrite_argument(animate)

    bench = commands.add_parser("bench", help="measure the model's speed against bare SimPy")
    bench.add_argument(
        "--workload",
        choices=WORKLOADS,
        default="run",
        help="run: one run as fms-bench run makes it (default: paper, 20,000 s, best of 3, "
        "then the suite scenarios); protocol: a training run of the protocol as fms-bench "
        "train makes it, its planning timed (default: paper-slow, 200,000 s, one repeat, no "
        "suite scenarios)",
    )
    bench.add_argument(
        "--scenario", default=None, metavar="NAME|FILE", help="default: the workload's"
    )
    bench.add_argument("--dispatcher", default="nsf", metavar="ID")
    bench.add_argument("--seed", type=seed, default=1, metavar="N")
    bench.add_argument(
        "--horizon",
        type=positive_float,
        default=None,
        metavar="SECONDS",
        help="default: the workload's",
    )
    bench.add_argument(
        "--repeat", type=int, default=None, metavar="N", help="best of N (default: the workload's)"
    )
    bench.add_argument("--no-suite", action="store_true", help="skip the suite scenarios' speeds")
    bench.add_argument(
        "--trace",
        action="store_true",
        help="also time the run traced (fms-bench run --trace) and print the ratio and the "
        "trace's size per simulated hour",
    )
    bench.add_argument(
        "--instructions",
        action="store_true",
        help="also count the run's and the bare loop's machine instructions under valgrind "
        "(callgrind) and print their ratio, which the machine's speed does not move (about "
        "50 times the run's time)",
    )

    sweep = commands.add_parser(
        "bench-sweep",
        help="time a sweep with 1 and 2 workers, local and on Dask, and print the speed-ups",
    )
    sweep.add_argument("--scenario", default="paper", metavar="NAME|FILE")
    sweep.add_argument(
        "--dispatcher",
        action="append",
        metavar="ID",
        help="repeatable (default: fcfs, hqf, nsf, mroqs)",
    )
    sweep.add_argument("--seeds", type=count, default=4, metavar="N", help="default 4")
    sweep.add_argument("--horizon", type=positive_float, default=20_000.0, metavar="SECONDS")
    sweep.add_argument(
        "--workers",
        type=count,
        action="append",
        metavar="N",
        help="worker counts to time; repeatable (default: 1 and 2)",
    )
    sweep.add_argument(
        "--executor",
        choices=("local", "dask"),
        action="append",
        help="executors to time; repeatable (default: local, and dask if installed)",
    )
    _reproduce_parser(commands)
    return parser


def _protocol_parsers(commands: Any) -> None:
    """``train`` and ``evaluate``: the train/evaluate protocol of learned dispatchers."""
    train = commands.add_parser(
        "train",
        help="train learners (a sweep with learning on); each run saves its policy",
        description="Run every combination of --scenario, --dispatcher (learners) and seed "
        f"with learning on; each run saves its policy as {TRAINED_POLICY} in its run "
        "directory. Then evaluate the frozen policies with: fms-bench evaluate OUT.",
    )
    what_arguments(train).add_argument(
        "--steps",
        type=count,
        metavar="N",
        help="the training budget of the deep-RL baselines (ppo, ppo-rule), in decisions "
        "(their setting steps; default: learners/data/ppo.toml's)",
    )
    where_arguments(train)
    setting_arguments(train)
    report_arguments(train)

    evaluate = commands.add_parser(
        "evaluate",
        help="evaluate trained policies frozen on held-out seeds, beside the rules",
        description="Load each policy of a train sweep frozen (no learning), run it on "
        f"held-out seeds ({HELD_OUT_START} upward by default, disjoint from the training "
        "seeds), run the rules on the same seeds (common random numbers), and write the "
        "results and the report comparing the online and the frozen results into --out "
        "(default: DIR/eval). The j-th held-out seed is "
        "evaluated by the policy of the j-th training seed (cycling if there are more).",
    )
    evaluate.add_argument(
        "dir", type=Path, metavar="DIR", help="output directory of fms-bench train"
    )
    what = evaluate.add_argument_group("what to run")
    what.add_argument(
        "--seed",
        action="append",
        type=seed,
        metavar="N",
        help="held-out seed; repeatable (default: as many as the training seeds, "
        f"from {HELD_OUT_START})",
    )
    what.add_argument(
        "--seeds",
        type=count,
        metavar="N",
        help=f"held-out seeds {HELD_OUT_START}..{HELD_OUT_START - 1}+N",
    )
    what.add_argument(
        "--horizon",
        type=positive_float,
        metavar="SECONDS",
        help="simulated seconds per run (default: the training horizon)",
    )
    what.add_argument(
        "--rule",
        action="append",
        metavar="ID",
        help="rule to run on the held-out seeds; repeatable (default: every industrial rule)",
    )
    what.add_argument(
        "--scenario",
        metavar="NAME|FILE",
        help="evaluate on this scenario (default: the one each policy trained on); "
        "another plant needs --allow-other-scenario",
    )
    what.add_argument(
        "--allow-other-scenario",
        action="store_true",
        help="accept policies trained on another scenario than --scenario (a transfer "
        "study; the runs are marked transfer in summary.json and results.csv)",
    )
    what.add_argument(
        "--allow-seed-overlap",
        action="store_true",
        help="accept held-out seeds that were training seeds",
    )
    what.add_argument(
        "--set",
        action="append",
        default=[],
        dest="settings",
        metavar="[NAME:]KEY=VALUE",
        help="a setting of the evaluated learners on top of their training settings, VALUE "
        "in TOML (--set evaluation_epsilon=0.01 keeps a little exploration in the AGV learners' "
        "greedy evaluation); NAME: for "
        "one dispatcher only",
    )
    what.add_argument(
        "--debug", action="store_true", help="check the plant's invariants after every event"
    )
    where_arguments(evaluate, out_default="DIR/eval")
    report_arguments(evaluate)


def _suite_parser(commands: Any) -> None:
    """``suite``: every dispatcher on every suite scenario, and the leaderboard."""
    suite = commands.add_parser(
        "suite",
        help="every dispatcher on every suite scenario; write the leaderboard",
        description="Run every registered dispatcher (or those named) on every suite "
        "scenario (or those named): the learners train on seeds 1..N and are evaluated frozen "
        f"on held-out seeds {HELD_OUT_START}.., the rules run on the same held-out seeds. "
        f"Writes OUT/train, OUT/eval, OUT/{LEADERBOARD_RUNS} and OUT/{LEADERBOARD_MD}.",
    )
    what = suite.add_argument_group("what to run")
    what.add_argument(
        "--scenario",
        action="append",
        metavar="NAME|FILE",
        help="repeatable (default: every built-in scenario with suite = true)",
    )
    what.add_argument(
        "--dispatcher",
        action="append",
        metavar="ID",
        help="repeatable (default: every registered dispatcher, plugins included)",
    )
    what.add_argument(
        "--seeds",
        type=count,
        metavar="N",
        help=f"training seeds 1..N and held-out seeds {HELD_OUT_START}.. (default: "
        f"{DEFAULT_SEEDS}; --quick: {QUICK['seeds']})",
    )
    what.add_argument(
        "--horizon",
        type=positive_float,
        metavar="SECONDS",
        help=f"simulated seconds per evaluation run (default: {DEFAULT_HORIZON_S:g}; "
        f"--quick: {QUICK['horizon_s']:g})",
    )
    what.add_argument(
        "--train-horizon",
        type=positive_float,
        metavar="SECONDS",
        help=f"simulated seconds per training run (default: {DEFAULT_TRAIN_HORIZON_S:g}; "
        f"--quick: {QUICK['train_horizon_s']:g})",
    )
    what.add_argument(
        "--quick",
        action="store_true",
        help="fewer seeds and shorter runs: a few minutes on 2 cores",
    )
    what.add_argument(
        "--debug", action="store_true", help="check the plant's invariants after every event"
    )
    where_arguments(suite)
    setting_arguments(suite)
    suite.add_argument(
        "--no-report", action="store_true", help="do not write the report of the held-out runs"
    )


def _reproduce_parser(commands: Any) -> None:
    rep = commands.add_parser(
        "reproduce",
        help="re-run every experiment of the paper and write the reproduction report",
        description="Run the paper's experiments (fms_bench/experiments/*.toml) through the "
        "sweep machinery and write DIR/reproduction.html and DIR/reproduction.md.",
    )
    rep.add_argument(
        "--only", action="append", default=[], metavar="NAME", help="one experiment; repeatable"
    )
    rep.add_argument("--seeds", type=count, metavar="N", help="seeds 1..N for every experiment")
    rep.add_argument(
        "--quick", action="store_true", help="every experiment reduced (verdicts marked quick)"
    )
    rep.add_argument(
        "--experiments",
        type=Path,
        metavar="DIR",
        help="the experiment definitions DIR/*.toml instead of the built-in ones",
    )
    where_arguments(rep, out_default="none, it is required")
