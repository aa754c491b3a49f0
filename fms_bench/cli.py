"""The ``fms-bench`` command line: ``list``, ``run``, ``train``, ``evaluate``, ``suite``,
``report``, ``animate``, ``bench``, ``bench-sweep``.

A user's mistake (unknown scenario or dispatcher, bad TOML, bad value, a setting a dispatcher
does not take) gets one line on stderr and exit code 2, before any run starts; runs already
finished keep their files. A run that fails is recorded and the sweep goes on; the command
then exits 1, naming the failed runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import testbeds
from dispatchers import UnknownDispatcherError, registered, resolve
from dispatchers.registry import INDUSTRIAL_RULES, DispatcherSpec
from fms.layout import LayoutError, load_layout
from fms.metrics import ceiling
from fms.plant import Plant
from fms.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    suite_scenarios,
)
from fms.streams import MAX_SEED
from fms_bench.bench import run_bench, run_trace_bench, time_sweep
from fms_bench.executors import (
    DASK_MISSING,
    ExecutorUnavailable,
    dask_available,
    make_executor,
)
from fms_bench.experiments import ExperimentError
from fms_bench.protocol import (
    HELD_OUT_START,
    PROTOCOL_FILE,
    TRAINED_POLICY,
    TrainedRun,
    check_fit,
    find_trained,
    pair_policies,
)
from fms_bench.runner import DispatcherRecipe, RunContext, RunSpec, check_traceable
from fms_bench.settings import (
    SettingsError,
    kwargs_for,
    load_config,
    merge,
    parse_set,
    validate,
)
from fms_bench.suite import (
    DEFAULT_HORIZON_S,
    DEFAULT_SEEDS,
    DEFAULT_TRAIN_HORIZON_S,
    LEADERBOARD_MD,
    LEADERBOARD_RUNS,
    QUICK,
    evaluation_specs,
    leaderboard_rows,
    plan,
    refusals,
    refused_rows,
    untrained_rows,
)
from fms_bench.sweep import RESULTS, differs, holds_results, is_complete, run_sweep
from fms_bench.workspace import git_commit, to_json, write_atomic
from learners.policy import PolicyError
from reports import ReportError, build_report
from reports.animation import AnimationError
from reports.leaderboard import leaderboard_markdown, write_runs_csv

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
USER_ERRORS = (ScenarioError, LayoutError, UnknownDispatcherError)


class UsageError(Exception):
    """A mistake in the command line that argparse cannot see."""


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive (got {text})")
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite (got {text})")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {text})")
    if value > MAX_SEED:  # the runs would finish and the report then fail on it
        raise argparse.ArgumentTypeError(f"must be <= {MAX_SEED} (2**63 - 1) (got {text})")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (got {text})")
    return value


def _what_arguments(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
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
        "--seed", action="append", type=_seed, metavar="N", help="seed; repeatable (default: 1)"
    )
    what.add_argument(
        "--seeds",
        type=_count,
        metavar="N",
        help="seeds 1..N (common random numbers: seed i is replication i of every dispatcher)",
    )
    what.add_argument(
        "--horizon",
        type=_positive_float,
        default=None,
        metavar="SECONDS",
        help="per run: simulated seconds on the plant, steps on the taxi and the trash task "
        "(default: 20000; 200000 steps on the trash task)",
    )
    what.add_argument(
        "--debug", action="store_true", help="check the plant's invariants after every event"
    )
    return what


def _where_arguments(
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
    where.add_argument(
        "--workers",
        type=_count,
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


def _setting_arguments(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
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


def _report_arguments(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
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


def _protocol_parsers(commands: Any) -> None:
    """``train`` and ``evaluate``: the train/evaluate protocol of learned dispatchers."""
    train = commands.add_parser(
        "train",
        help="train learners (a sweep with learning on); each run saves its policy",
        description="Run every combination of --scenario, --dispatcher (learners) and seed "
        f"with learning on; each run saves its policy as {TRAINED_POLICY} in its run "
        "directory. Then evaluate the frozen policies with: fms-bench evaluate OUT.",
    )
    _what_arguments(train)
    _where_arguments(train)
    _setting_arguments(train)
    _report_arguments(train)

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
        type=_seed,
        metavar="N",
        help="held-out seed; repeatable (default: as many as the training seeds, "
        f"from {HELD_OUT_START})",
    )
    what.add_argument(
        "--seeds",
        type=_count,
        metavar="N",
        help=f"held-out seeds {HELD_OUT_START}..{HELD_OUT_START - 1}+N",
    )
    what.add_argument(
        "--horizon",
        type=_positive_float,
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
    _where_arguments(evaluate, out_default="DIR/eval")
    _report_arguments(evaluate)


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
        type=_count,
        metavar="N",
        help=f"training seeds 1..N and held-out seeds {HELD_OUT_START}.. (default: "
        f"{DEFAULT_SEEDS}; --quick: {QUICK['seeds']})",
    )
    what.add_argument(
        "--horizon",
        type=_positive_float,
        metavar="SECONDS",
        help=f"simulated seconds per evaluation run (default: {DEFAULT_HORIZON_S:g}; "
        f"--quick: {QUICK['horizon_s']:g})",
    )
    what.add_argument(
        "--train-horizon",
        type=_positive_float,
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
    _where_arguments(suite)
    _setting_arguments(suite)
    suite.add_argument(
        "--no-report", action="store_true", help="do not write the report of the held-out runs"
    )


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    _what_arguments(run).add_argument(
        "--trace",
        action="store_true",
        help="record AGV positions, loads and buffer levels at every event into each run's "
        "trace.npz (for fms-bench animate; plant scenarios only)",
    )
    _where_arguments(run)
    learn = _setting_arguments(run)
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
    _report_arguments(run)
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

    bench = commands.add_parser("bench", help="measure the model's speed against bare SimPy")
    bench.add_argument("--scenario", default="paper", metavar="NAME|FILE")
    bench.add_argument("--dispatcher", default="nsf", metavar="ID")
    bench.add_argument("--seed", type=_seed, default=1, metavar="N")
    bench.add_argument("--horizon", type=_positive_float, default=20_000.0, metavar="SECONDS")
    bench.add_argument("--repeat", type=int, default=3, metavar="N", help="best of N (default 3)")
    bench.add_argument("--no-suite", action="store_true", help="skip the suite scenarios' speeds")
    bench.add_argument(
        "--trace",
        action="store_true",
        help="also time the run traced (fms-bench run --trace) and print the ratio and the "
        "trace's size per simulated hour",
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
    sweep.add_argument("--seeds", type=_count, default=4, metavar="N", help="default 4")
    sweep.add_argument("--horizon", type=_positive_float, default=20_000.0, metavar="SECONDS")
    sweep.add_argument(
        "--workers",
        type=_count,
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
    rep.add_argument("--seeds", type=_count, metavar="N", help="seeds 1..N for every experiment")
    rep.add_argument(
        "--quick", action="store_true", help="every experiment reduced (verdicts marked quick)"
    )
    rep.add_argument(
        "--experiments",
        type=Path,
        metavar="DIR",
        help="the experiment definitions DIR/*.toml instead of the built-in ones",
    )
    _where_arguments(rep, out_default="none, it is required")


def _load_scenarios(sources: Sequence[str]) -> list[Scenario]:
    # Any testbed's scenario (testbeds.load_scenario reads the file's testbed key).
    scenarios = [testbeds.load_scenario(source) for source in sources]
    seen: dict[str, str] = {}
    for source, scenario in zip(sources, scenarios, strict=True):
        if scenario.name in seen and seen[scenario.name] != source:
            raise UsageError(
                f"scenarios {seen[scenario.name]!r} and {source!r} are both named "
                f"{scenario.name!r}; give one of them another name"
            )
        seen[scenario.name] = source
        # A bad layout file, or a scenario that does not fit it, fails now, not in every run.
        testbeds.of(scenario).check(scenario, source)
    return list({scenario.name: scenario for scenario in scenarios}.values())


def _check_writable(directory: Path, what: str) -> None:
    """Refuse a folder that cannot be written, before anything is computed or replaced.

    Creates ``directory`` if needed and writes and removes a probe file in it; files already
    there are not touched.
    """
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"{what} {directory}: exists and is not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".fms-bench-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as error:
        raise UsageError(
            f"{what} {directory}: cannot write there ({error.strerror or error})"
        ) from None


def _plugin_health(spec: DispatcherSpec) -> str:
    """``spec``'s summary, marked BROKEN with the reason if it is a plugin that cannot load."""
    if spec.family != "plugin":
        return spec.summary  # the built-ins are tested; importing them all would be slow
    try:
        spec.load()
    except UnknownDispatcherError as error:
        return f"BROKEN: {error}"
    return spec.summary


def _command_list() -> int:
    names = testbeds.builtin_scenarios()
    specs = registered()
    # One width for both tables, so that long ids (plugins) keep the columns aligned.
    width = max(len(text) for text in [*names, *(spec.id for spec in specs)])
    print("scenarios:")
    for name in names:
        scenario = testbeds.load_scenario(name)
        summary = scenario.description.splitlines()[0] if scenario.description else ""
        if getattr(scenario, "suite", False):  # plant scenarios belong to the suite or not
            summary = f"[suite, {scenario.metrics.score}] {summary}"
        print(f"  {name:<{width}}  {summary}".rstrip())
    print("dispatchers:")
    for spec in specs:
        print(f"  {spec.id:<{width}}  {spec.family:<8} {_plugin_health(spec)}".rstrip())
    return 0


def _format_score(row: dict[str, Any]) -> str:
    """The run's score with its unit: the demanded mix per minute, or flow time."""
    score = row.get("score")
    if not isinstance(score, int | float) or math.isnan(score):
        return ""
    if row.get("score_name") == "flow_time":
        return f"{score:.0f} s flow"
    return f"{score:.3f}/min"


def _format_table(rows: list[dict[str, Any]]) -> str:
    header = (
        "scenario",
        "dispatcher",
        "seed",
        "score",
        "unserved",
        "thr/min",
        "ceiling",
        "share",
        "delivered",
        "wall s",
    )
    lines = [header]
    for row in rows:
        if row["status"] != "ok":
            lines.append(
                (row["scenario"], row["dispatcher"], str(row["seed"]), "failed", *[""] * 6)
            )
            continue
        if row["throughput_per_min"] is None:  # another testbed: its own headline measure
            lines.append(
                (
                    row["scenario"],
                    row["dispatcher"],
                    str(row["seed"]),
                    "",
                    "",
                    f"{row['headline']} {row['headline_value']:.3f}",
                    "",
                    "",
                    "",
                    f"{row['wall_s']:.2f}",
                )
            )
            continue
        lines.append(
            (
                row["scenario"],
                row["dispatcher"],
                str(row["seed"]),
                _format_score(row),
                f"⚠ {row['underserved_types']}" if row.get("underserved_types") else "",
                f"{row['throughput_per_min']:.3f}",
                f"{row['bound_per_min']:.3f}",
                f"{row['share_of_bound']:.1%}",
                str(row["assemblies_delivered"]),
                f"{row['wall_s']:.2f}",
            )
        )
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(line, widths, strict=True)) for line in lines
    )


def _policy_path(template: str, spec: RunSpec, n_runs: int, out: Path) -> Path:
    if "{run}" in template:
        return Path(template.replace("{run}", spec.name))
    if n_runs > 1:
        return spec.directory(out) / Path(template).name
    return Path(template)


def _seeds(args: argparse.Namespace) -> list[int]:
    if args.seeds is not None and args.seed:
        raise UsageError("give either --seed (repeatable) or --seeds N, not both")
    if args.seeds is not None:
        return list(range(1, args.seeds + 1))
    return list(dict.fromkeys(args.seed or [1]))


def _recipes(args: argparse.Namespace, scenarios: Sequence[Any] = ()) -> list[DispatcherRecipe]:
    ids = list(dict.fromkeys(resolve(name).id for name in (args.dispatcher or INDUSTRIAL_RULES)))
    configs = [load_config(path) for path in args.config]
    settings = [parse_set(text) for text in args.settings]
    for setting in settings:
        if setting.scope is not None and resolve(setting.scope).id not in ids:
            raise UsageError(
                f"--set {setting.text!r}: dispatcher {setting.scope!r} is not in this sweep "
                f"({', '.join(ids)})"
            )
    recipes = [DispatcherRecipe.resolve(d, kwargs_for(d, configs, settings)) for d in ids]
    hooks = [
        hook
        for hook, wanted in (
            ("save", args.save_policy),
            ("load", args.load_policy),
            ("eval", args.evaluation),
        )
        if wanted
    ]
    for recipe in recipes:
        validate(recipe, hooks, scenarios)
    return recipes


def _check_fits(scenarios: Sequence[Scenario], recipes: Sequence[DispatcherRecipe]) -> None:
    """Refuse, before any run, a dispatcher that refuses a scenario when bound to its plant.

    A dispatcher says it cannot drive a plant by raising ValueError in ``bind`` (a plugin
    that cannot drive zone control, say); binding costs no
    simulation, so every pair is tried once here and the refusal becomes one line, exit 2.
    """
    for scenario in scenarios:
        if not isinstance(scenario, Scenario):
            continue  # another testbed's scenario: its testbed checks its controllers
        layout = load_layout(scenario.layout)
        for recipe in recipes:
            dispatcher: Any = recipe.factory()(**{**recipe.defaults, **recipe.kwargs})
            try:
                Plant(scenario, layout, dispatcher, seed=0)
            except ValueError as error:
                raise UsageError(
                    f"--dispatcher {recipe.id} cannot run scenario {scenario.name!r}: {error}"
                ) from None
            except Exception:  # a broken plugin: its runs record the error, as without this check
                continue


def _check_policy(
    recipe: DispatcherRecipe,
    path: Path,
    scenario: Scenario,
    checked: set[tuple[str, Path]],
    *,
    allow_other_scenario: bool,
    label: str = "--load-policy: ",
) -> None:
    """Check a policy file before the sweep, so a mismatched or corrupt one stops it with
    exit 2: what it was trained on (``fms_bench.protocol.check_fit``), then the dispatcher's
    own ``load_policy``, once per file. ``label`` starts the error's line."""
    try:
        check_fit(
            path,
            dispatcher=recipe.id,
            scenario=scenario,
            allow_other_scenario=allow_other_scenario,
        )
    except PolicyError as error:
        raise UsageError(f"{label}{error}") from None
    if (recipe.id, path) in checked:
        return
    checked.add((recipe.id, path))
    dispatcher: Any = recipe.factory()(**{**recipe.defaults, **recipe.kwargs})
    try:
        dispatcher.load_policy(path)
    except ValueError as error:  # the learners' PolicyError is a ValueError
        raise UsageError(f"{label}{error}") from None


def _refuse_changed_runs(specs: Sequence[RunSpec], out: Path) -> None:
    """``--resume`` completes a sweep; it never replaces a finished run of other settings."""
    changed = [(spec, reason) for spec in specs if (reason := differs(spec, out)) is not None]
    if changed:
        spec, reason = changed[0]
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        raise UsageError(
            f"--resume: {spec.directory(out)} holds a finished run of other settings: "
            f"{reason}{more}; resume with the sweep's own settings, or choose another --out"
        )


def _warn_warmup(scenario: Scenario, horizon_s: float) -> None:
    """One line when the warm-up covers the whole run, so throughput is counted from 0 s."""
    warmup = getattr(scenario.metrics, "warmup_s", None)
    if warmup is not None and warmup >= horizon_s:
        print(
            f"fms-bench: warning: scenario {scenario.name!r}: metrics.warmup_s = {warmup:g} s is "
            f"not shorter than --horizon {horizon_s:g} s, so throughput is measured from 0 s "
            "(summary.json says warmup_s = 0)",
            file=sys.stderr,
        )


def _check_executor(args: argparse.Namespace) -> None:
    if args.scheduler is not None and args.executor != "dask":
        raise UsageError("--scheduler ADDRESS needs --executor dask")
    if args.executor == "dask" and not dask_available():
        raise UsageError(DASK_MISSING)


def _check_baseline(args: argparse.Namespace, ids: Sequence[str]) -> None:
    if args.baseline is not None:
        baseline = resolve(args.baseline).id
        if baseline not in ids:
            raise UsageError(
                f"--baseline {args.baseline!r} is not in this sweep ({', '.join(ids)})"
            )


def _output_dir(args: argparse.Namespace, default: Path | None = None) -> Path:
    out: Path = args.out or default or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    if not args.resume and holds_results(out):
        raise UsageError(
            f"--out {out} already holds results; add --resume to complete that sweep "
            "(finished runs are kept), or choose another --out"
        )
    return out


def _context(args: argparse.Namespace) -> RunContext:
    return RunContext(
        command_line=tuple(["fms-bench", *sys.argv[1:]] if _argv is None else _argv),
        executor=args.executor,
        workers=args.workers or os.cpu_count() or 1,
        scheduler=args.scheduler,
        git_commit=git_commit(),
    )


FIRST_SCENARIOS = ("paper", "paper-fleet")
"""What ``run`` runs when told neither scenarios nor dispatchers: the paper's plant, where
every rule ties at the machines' pace, and a fleet-bound suite scenario, where the rules
differ (the README's first command)."""


def _default_scenarios(args: argparse.Namespace) -> list[str]:
    """``FIRST_SCENARIOS`` for a bare ``run`` (no ``--dispatcher``, no policy options);
    otherwise ``paper``, as every other command."""
    bare = args.dispatcher is None and args.load_policy is None and args.save_policy is None
    return list(FIRST_SCENARIOS) if bare else ["paper"]


DEFAULT_HORIZON = 20_000.0
"""``--horizon`` when the command line gives none and the testbed names no default."""


def _horizon(args: argparse.Namespace, scenario: Any) -> float:
    """``--horizon``, or the scenario's testbed's ``default_horizon`` if it has one (the
    trash task's episodes need more steps than a plant needs seconds), else 20,000."""
    if args.horizon is not None:
        return float(args.horizon)
    return float(getattr(testbeds.of(scenario), "default_horizon", DEFAULT_HORIZON))


def _check_horizon_unit(scenario: Any, horizon: float) -> None:
    """A testbed that counts steps refuses a fractional horizon before any run."""
    testbed = testbeds.of(scenario)
    if testbed.horizon_unit == "steps" and horizon != int(horizon):
        raise UsageError(
            f"--horizon {horizon:g}: scenario {scenario.name!r} counts whole steps "
            f"(testbed {testbed.name!r})"
        )


def _command_run(args: argparse.Namespace) -> int:
    seeds = _seeds(args)
    _check_executor(args)
    scenarios = _load_scenarios(args.scenario or _default_scenarios(args))
    recipes = _recipes(args, scenarios)
    _check_fits(scenarios, recipes)
    _check_baseline(args, [recipe.id for recipe in recipes])
    out = _output_dir(args)
    context = _context(args)
    n_runs = len(scenarios) * len(recipes) * len(seeds)
    checked: set[tuple[str, Path]] = set()
    specs = []
    for scenario in scenarios:
        _check_horizon_unit(scenario, _horizon(args, scenario))
        if args.trace:
            check_traceable(scenario)  # another testbed's scenario: refused before any run
        for recipe in recipes:
            for seed in seeds:
                spec = RunSpec(
                    scenario=scenario,
                    dispatcher=recipe,
                    seed=seed,
                    horizon_s=_horizon(args, scenario),
                    debug=args.debug,
                    evaluation=args.evaluation,
                    allow_other_scenario=args.allow_other_scenario,
                    trace=args.trace,
                    context=context,
                )
                load = save = None
                if args.load_policy is not None:
                    load = _policy_path(args.load_policy, spec, 1, out)
                    if not load.exists():
                        raise UsageError(f"--load-policy {args.load_policy}: no such file {load}")
                    _check_policy(
                        recipe,
                        load,
                        scenario,
                        checked,
                        allow_other_scenario=args.allow_other_scenario,
                    )
                if args.save_policy is not None:
                    save = _policy_path(args.save_policy, spec, n_runs, out)
                specs.append(dataclasses.replace(spec, load_policy=load, save_policy=save))
    return _execute(args, specs, out)


def _execute(args: argparse.Namespace, specs: Sequence[RunSpec], out: Path) -> int:
    """Run ``specs`` into ``out`` as a sweep, print the table, write the report."""
    if args.resume:
        _refuse_changed_runs(specs, out)
    todo = [spec for spec in specs if not (args.resume and is_complete(spec, out))]
    _check_writable(out, "--out")
    for scenario, horizon_s in {(spec.scenario, spec.horizon_s) for spec in specs}:
        _warn_warmup(scenario, horizon_s)
    workers = args.workers or os.cpu_count() or 1
    context = specs[0].context if specs else _context(args)
    executor = make_executor(
        args.executor, workers=workers, n_jobs=max(1, len(todo)), scheduler=args.scheduler
    )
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
    rows = [row for row in result.rows if _row_dir(out, row).resolve() in ours]
    print(_format_table(rows))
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
            print(f"fms-bench: report not written: {_os_error(error)}", file=sys.stderr)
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


def _command_train(args: argparse.Namespace) -> int:
    if not args.dispatcher:
        raise UsageError(
            "train needs --dispatcher: the learner(s) to train, e.g. --dispatcher coop-hrl"
        )
    # train is run with every policy saved into its run directory, learning on.
    args.save_policy, args.load_policy, args.evaluation = TRAINED_POLICY, None, False
    seeds = _seeds(args)
    _check_executor(args)
    scenarios = _load_scenarios(args.scenario or ["paper"])
    recipes = _recipes(args, scenarios)
    _check_fits(scenarios, recipes)
    _check_baseline(args, [recipe.id for recipe in recipes])
    out = _output_dir(args)
    context = _context(args)
    specs = []
    for scenario in scenarios:
        _check_horizon_unit(scenario, _horizon(args, scenario))
        for recipe in recipes:
            for seed in seeds:
                spec = RunSpec(
                    scenario=scenario,
                    dispatcher=recipe,
                    seed=seed,
                    horizon_s=_horizon(args, scenario),
                    debug=args.debug,
                    context=context,
                )
                save = spec.directory(out) / TRAINED_POLICY
                specs.append(dataclasses.replace(spec, save_policy=save))
    return _execute(args, specs, out)


def _held_out(args: argparse.Namespace, trained: list[TrainedRun]) -> list[int]:
    if args.seeds is not None and args.seed:
        raise UsageError("give either --seed (repeatable) or --seeds N, not both")
    if args.seed:
        held = list(dict.fromkeys(args.seed))
    else:
        groups: dict[tuple[str, str], int] = {}
        for run in trained:
            key = (run.scenario.name, run.dispatcher)
            groups[key] = groups.get(key, 0) + 1
        n = args.seeds if args.seeds is not None else max(groups.values())
        held = list(range(HELD_OUT_START, HELD_OUT_START + n))
    training = sorted({run.seed for run in trained})
    overlap = sorted(set(held) & set(training))
    if overlap and not args.allow_seed_overlap:
        raise UsageError(
            f"held-out seed(s) {', '.join(map(str, overlap))} were training seeds of "
            f"{args.dir} ({', '.join(map(str, training))}); choose disjoint seeds (default "
            f"{HELD_OUT_START} upward) or add --allow-seed-overlap"
        )
    return held


def _command_evaluate(args: argparse.Namespace) -> int:
    if not args.dir.is_dir():
        raise UsageError(f"{args.dir}: no such directory (the --out of fms-bench train)")
    trained = find_trained(args.dir)
    if not trained:
        raise UsageError(
            f"{args.dir}: no trained policies (no run directory with summary.json and "
            f"{TRAINED_POLICY}); train first with fms-bench train --out {args.dir}"
        )
    _check_executor(args)
    held = _held_out(args, trained)
    horizons = sorted({run.horizon_s for run in trained})
    if args.horizon is None and len(horizons) > 1:
        raise UsageError(
            f"{args.dir}: the policies trained for different horizons "
            f"({', '.join(f'{h:g}' for h in horizons)} s); give --horizon"
        )
    horizon = args.horizon if args.horizon is not None else horizons[0]
    chosen = _load_scenarios([args.scenario])[0] if args.scenario is not None else None
    settings = [parse_set(text) for text in args.settings]
    evaluated = [chosen] if chosen is not None else [run.scenario for run in trained]

    def rules_for(scenario: Any) -> list[DispatcherRecipe]:
        # The testbed's own baselines unless --rule names some (the plant: the industrial
        # rules).
        names = args.rule or testbeds.of(scenario).baselines or INDUSTRIAL_RULES
        return list({r.id: r for r in (DispatcherRecipe.resolve(n) for n in names)}.values())

    rules = list({r.id: r for s in evaluated for r in rules_for(s)}.values())
    for rule in rules:
        validate(rule, (), [s for s in evaluated if rule in rules_for(s)])
    groups: dict[tuple[str, str], list[TrainedRun]] = {}
    for run in trained:
        groups.setdefault((run.scenario.name, run.dispatcher), []).append(run)
    ids = [*dict.fromkeys(dispatcher for _, dispatcher in groups), *(r.id for r in rules)]
    _check_baseline(args, ids)
    out = _output_dir(args, default=args.dir / "eval")
    context = _context(args)
    checked: set[tuple[str, Path]] = set()
    specs: list[RunSpec] = []
    scenarios: dict[str, Scenario] = {}
    pairing: dict[str, dict[str, int]] = {}
    for (_, dispatcher), runs in groups.items():
        scenario = chosen if chosen is not None else runs[0].scenario
        if scenarios.get(scenario.name, scenario) != scenario:
            raise UsageError(
                f"{args.dir}: two different scenarios are named {scenario.name!r}; "
                "evaluate them separately with --scenario"
            )
        scenarios[scenario.name] = scenario
        overrides = kwargs_for(dispatcher, [], settings)
        recipe = DispatcherRecipe.resolve(dispatcher, merge(runs[0].kwargs, overrides))
        validate(recipe)
        pairs = pair_policies(runs, held)
        pairing[f"{scenario.name}/{recipe.id}"] = {str(s): run.seed for s, run in pairs.items()}
        for seed, run in pairs.items():
            recipe = DispatcherRecipe.resolve(dispatcher, merge(run.kwargs, overrides))
            _check_policy(
                recipe,
                run.policy,
                scenario,
                checked,
                allow_other_scenario=args.allow_other_scenario,
                label="",
            )
            specs.append(
                RunSpec(
                    scenario=scenario,
                    dispatcher=recipe,
                    seed=seed,
                    horizon_s=horizon,
                    debug=args.debug,
                    load_policy=run.policy,
                    evaluation=True,
                    allow_other_scenario=args.allow_other_scenario,
                    context=context,
                )
            )
    for scenario in scenarios.values():
        for rule in rules_for(scenario):
            for seed in held:
                specs.append(
                    RunSpec(
                        scenario=scenario,
                        dispatcher=rule,
                        seed=seed,
                        horizon_s=horizon,
                        debug=args.debug,
                        context=context,
                    )
                )
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "training_dir": os.path.relpath(args.dir.resolve(), out.resolve()),
        "training_seeds": sorted({run.seed for run in trained}),
        "held_out_seeds": held,
        "horizon_s": horizon,
        "pairing": pairing,
        "rules": [rule.id for rule in rules],
    }
    write_atomic(out / PROTOCOL_FILE, to_json(record))
    return _execute(args, specs, out)


def _suite_recipes(args: argparse.Namespace) -> tuple[list[DispatcherRecipe], dict[str, str]]:
    """The suite's dispatchers with their settings, and each one's family.

    Named ones must load (exit 2 otherwise); of every registered one, a plugin that cannot
    be imported is left out with a warning line.
    """
    if args.dispatcher:
        names = [resolve(name).id for name in args.dispatcher]
    else:
        names = []
        for spec in registered():
            if spec.family == "plugin" and _plugin_health(spec).startswith("BROKEN"):
                print(f"fms-bench: warning: leaving out {_plugin_health(spec)}", file=sys.stderr)
                continue
            if getattr(spec.load(), "testbed", "fms") != "fms":
                continue  # a controller of another testbed (the taxi's, the trash task's)
            names.append(spec.id)
    args.dispatcher = list(dict.fromkeys(names))
    args.save_policy = args.load_policy = None
    args.evaluation = False
    recipes = _recipes(args)
    return recipes, {recipe.id: resolve(recipe.id).family for recipe in recipes}


def _sweep_into(
    args: argparse.Namespace, specs: Sequence[RunSpec], out: Path, what: str
) -> tuple[int, list[tuple[str, str]]]:
    """Run one stage of the suite; (exit code so far, failed runs)."""
    if args.resume:
        _refuse_changed_runs(specs, out)
    elif holds_results(out):
        raise UsageError(
            f"--out {out.parent} already holds results; add --resume to complete that suite, "
            "or choose another --out"
        )
    _check_writable(out, "--out")
    todo = [spec for spec in specs if not (args.resume and is_complete(spec, out))]
    workers = args.workers or os.cpu_count() or 1
    executor = make_executor(
        args.executor, workers=workers, n_jobs=max(1, len(todo)), scheduler=args.scheduler
    )
    context = dataclasses.replace(
        specs[0].context, executor=executor.kind, workers=executor.workers
    )
    specs = [dataclasses.replace(spec, context=context) for spec in specs]
    if not args.quiet:
        print(
            f"fms-bench: {what}: {len(specs)} run(s) into {out}: {len(todo)} to run",
            file=sys.stderr,
        )
    result = run_sweep(
        specs,
        out,
        executor,
        resume=args.resume,
        bar=sys.stderr.isatty() and not args.quiet,
        quiet=args.quiet,
    )
    if result.interrupted:
        print(
            f"fms-bench: interrupted: finished runs are kept in {out}; rerun with --resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED, result.failed
    return 0, result.failed


def _command_suite(args: argparse.Namespace) -> int:
    _check_executor(args)
    names = args.scenario or suite_scenarios()
    if not names:
        raise UsageError("no built-in scenario has suite = true; name scenarios with --scenario")
    scenarios = _load_scenarios(names)
    recipes, families = _suite_recipes(args)
    seeds = args.seeds or (QUICK["seeds"] if args.quick else DEFAULT_SEEDS)
    horizon = args.horizon or (QUICK["horizon_s"] if args.quick else DEFAULT_HORIZON_S)
    train_horizon = args.train_horizon or (
        QUICK["train_horizon_s"] if args.quick else DEFAULT_TRAIN_HORIZON_S
    )
    out: Path = args.out or Path("runs") / datetime.now().strftime("suite-%Y%m%d-%H%M%S")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    context = _context(args)
    refused = refusals(scenarios, recipes)
    for (name, dispatcher), message in refused.items():
        if not args.quiet:
            print(f"fms-bench: {dispatcher} refuses {name}: {message}", file=sys.stderr)
    suite = plan(
        scenarios,
        recipes,
        families,
        seeds=int(seeds),
        horizon_s=float(horizon),
        train_horizon_s=float(train_horizon),
        out=out / "train",
        context=context,
        refused=refused,
        debug=args.debug,
    )
    failed: list[tuple[str, str]] = []
    if suite.train:
        code, failures = _sweep_into(args, suite.train, out / "train", "training")
        failed += failures
        if code:
            return code
    specs = evaluation_specs(
        suite,
        scenarios,
        recipes,
        out / "train",
        context=context,
        refused=refused,
        debug=args.debug,
    )
    code, failures = _sweep_into(args, specs, out / "eval", "held-out runs")
    failed += failures
    if code:
        return code
    rows = leaderboard_rows(specs, out / "eval", families)
    rows += untrained_rows(suite, out / "train", specs)
    rows += refused_rows(refused, scenarios, families)
    write_runs_csv(rows, out / LEADERBOARD_RUNS)
    table = leaderboard_markdown(rows)
    write_atomic(out / LEADERBOARD_MD, table)
    print(table, end="")
    print(f"leaderboard: {out / LEADERBOARD_MD} (runs: {out / LEADERBOARD_RUNS})")
    if not args.no_report:
        try:
            path = build_report([out / "eval"], out=out / "eval", baseline=None)
        except (ReportError, OSError) as error:
            print(f"fms-bench: report not written: {error}", file=sys.stderr)
        else:
            print(f"report: {path}")
    if failed:
        names_failed = "; ".join(f"{name} ({error})" for name, error in failed)
        print(f"fms-bench: {len(failed)} run(s) failed: {names_failed}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _row_dir(out: Path, row: dict[str, Any]) -> Path:
    return out / str(row["scenario"]) / str(row["dispatcher"]) / f"seed-{row['seed']}"


def _command_report(args: argparse.Namespace) -> int:
    for directory in args.dirs:
        if not directory.is_dir():
            raise UsageError(f"{directory}: no such directory")
    out = args.out or args.dirs[0]
    _check_writable(out, "--out" if args.out else "report folder (the first DIR; give --out)")
    path = build_report(args.dirs, out=out, baseline=args.baseline)
    print(f"report: {path}")
    print(f"        {path.with_suffix('.md')}")
    return 0


def _command_reproduce(args: argparse.Namespace) -> int:
    from fms_bench.experiments import builtin_experiments, load_experiments, select
    from fms_bench.reproduce import holds_reproduction, plan, reproduce
    from reports.reproduction import write_reproduction

    if args.out is None:
        raise UsageError("reproduce needs --out DIR")
    _check_executor(args)
    if not args.resume and holds_reproduction(args.out):
        raise UsageError(
            f"--out {args.out} already holds a reproduction; add --resume to complete it, "
            "or choose another --out"
        )
    definitions = (
        builtin_experiments() if args.experiments is None else load_experiments(args.experiments)
    )
    planned = plan(
        select(definitions, args.only),
        quick=args.quick,
        seeds=args.seeds,
        context=_context(args),
    )
    _check_writable(args.out, "--out")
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
        command=_context(args).command_line,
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


def _command_animate(args: argparse.Namespace) -> int:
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


def _command_bench_sweep(args: argparse.Namespace) -> int:
    scenario = _load_scenarios([args.scenario])[0]
    names = args.dispatcher or ["fcfs", "hqf", "nsf", "mroqs"]
    recipes = [DispatcherRecipe.resolve(name) for name in dict.fromkeys(names)]
    seeds = range(1, args.seeds + 1)
    worker_counts = list(dict.fromkeys(args.workers or [1, 2]))
    executors = list(dict.fromkeys(args.executor or ["local", "dask"]))
    if "dask" in executors and not dask_available():
        if args.executor:
            raise UsageError(DASK_MISSING)
        executors.remove("dask")
        print(f"fms-bench: skipping dask: {DASK_MISSING}", file=sys.stderr)
    specs = [
        RunSpec(scenario=scenario, dispatcher=r, seed=seed, horizon_s=args.horizon)
        for r in recipes
        for seed in seeds
    ]
    print(
        f"sweep: scenario {scenario.name}, {len(recipes)} dispatchers "
        f"({', '.join(r.id for r in recipes)}) x {args.seeds} seeds x {args.horizon:g} "
        f"simulated s = {len(specs)} runs; {os.cpu_count()} cores"
    )
    print("wall time is end to end: executor start-up, runs, file writes, shut-down")
    print(
        f"{'executor':<10}{'workers':>8}{'wall s':>10}{'speed-up':>10}{'runs s':>10}"
        f"{'cpu s':>10}{'load':>7}"
    )
    with tempfile.TemporaryDirectory(prefix="fms-bench-sweep-") as tmp:
        for kind in executors:
            first: float | None = None
            for workers in worker_counts:
                timing = time_sweep(
                    specs, executor=kind, workers=workers, out=Path(tmp) / f"{kind}-{workers}"
                )
                first = timing.wall_s if first is None else first
                print(
                    f"{kind:<10}{workers:>8}{timing.wall_s:>10.2f}{first / timing.wall_s:>9.2f}x"
                    f"{timing.run_wall_s:>10.2f}{timing.cpu_s:>10.2f}{timing.load:>7.2f}",
                    flush=True,
                )
    print("speed-up: against the same executor's first worker count")
    print("runs s: the runs' own wall times, summed; cpu s: CPU time of this process and workers")
    print("load: 1-minute load average at the start (with other work on the machine, 2 workers")
    print("on 2 cores cannot reach 2x)")
    return 0


def _command_bench(args: argparse.Namespace) -> int:
    scenario = _load_scenarios([args.scenario])[0]
    if args.repeat < 1:
        raise UsageError(f"--repeat must be >= 1 (got {args.repeat})")
    bound = ceiling(scenario, load_layout(scenario.layout))
    result = run_bench(
        scenario,
        dispatcher=args.dispatcher,
        seed=args.seed,
        horizon_s=args.horizon,
        repeat=args.repeat,
    )
    print(
        f"scenario {scenario.name}, dispatcher {resolve(args.dispatcher).id}, seed {args.seed}, "
        f"{args.horizon:g} simulated s (ceiling {bound.per_min:.3f}/min), best of {args.repeat}"
    )
    print(f"primitive actions:           {result.primitive_actions}")
    print(f"model wall time:             {result.model_s:.3f} s")
    print(f"primitive actions per s:     {result.actions_per_s:,.0f}")
    print(f"bare SimPy events per s:     {result.bare_events_per_s:,.0f}")
    print(f"cost per action / bare event: {result.cost_ratio:.2f}")
    print(f"throughput per min:          {result.throughput_per_min:.3f}")
    print(f"peak memory (RSS):           {result.peak_rss_mib:,.1f} MiB")
    stats = result.dispatcher_stats
    if stats and "table_entries" in stats:
        print(f"learned table entries:       {stats['table_entries']:,}")
        print(f"learned table bytes:         {stats.get('table_bytes', 0):,}")
    if args.trace:
        check_traceable(scenario)
        traced = run_trace_bench(
            scenario,
            dispatcher=args.dispatcher,
            seed=args.seed,
            horizon_s=args.horizon,
            repeat=args.repeat,
        )
        print(f"tracing, best of {args.repeat}, untraced and traced runs alternately:")
        print(f"  untraced run:              {traced.untraced_s:.3f} s")
        print(f"  traced run:                {traced.traced_s:.3f} s")
        print(f"  traced, trace.npz written: {traced.traced_saved_s:.3f} s")
        print(f"  traced / untraced:         {traced.ratio:.2f}x")
        print(f"  trace rows (AGVs, levels): {traced.agv_rows:,}, {traced.levels_rows:,}")
        print(
            f"  trace.npz:                 {traced.file_bytes / 1e6:,.2f} MB, "
            f"{traced.bytes_per_hour / 1e6:,.3f} MB per simulated hour"
        )
    if not args.no_suite:
        _bench_suite(args)
    return 0


def _bench_suite(args: argparse.Namespace) -> None:
    """The suite scenarios' speeds, with the same dispatcher, seed, horizon and repeats."""
    print(f"suite scenarios ({args.horizon:g} simulated s, best of {args.repeat}):")
    print(f"  {'scenario':<18}{'primitive actions':>18}{'wall s':>9}{'actions per s':>15}")
    for name in suite_scenarios():
        suite = run_bench(
            load_scenario(name),
            dispatcher=args.dispatcher,
            seed=args.seed,
            horizon_s=args.horizon,
            repeat=args.repeat,
        )
        print(
            f"  {name:<18}{suite.primitive_actions:>18,}{suite.model_s:>9.3f}"
            f"{suite.actions_per_s:>15,.0f}"
        )


def _os_error(error: OSError) -> str:
    """One line for a file system error: the path and the reason, no traceback."""
    where = f"{error.filename}: " if error.filename else ""
    return f"{where}{error.strerror or error}"


_argv: tuple[str, ...] | None = None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fms-bench`` console script; returns the exit code.

    0: done; 1: some runs failed (named on stderr); 2: a usage error, before any run;
    130: interrupted.
    """
    global _argv
    _argv = None if argv is None else ("fms-bench", *argv)
    args = _parser().parse_args(argv)
    commands = {
        "list": lambda: _command_list(),
        "run": lambda: _command_run(args),
        "train": lambda: _command_train(args),
        "evaluate": lambda: _command_evaluate(args),
        "suite": lambda: _command_suite(args),
        "report": lambda: _command_report(args),
        "animate": lambda: _command_animate(args),
        "bench": lambda: _command_bench(args),
        "bench-sweep": lambda: _command_bench_sweep(args),
        "reproduce": lambda: _command_reproduce(args),
    }
    try:
        return commands[args.command]()
    except (
        *USER_ERRORS,
        UsageError,
        SettingsError,
        ReportError,
        ExecutorUnavailable,
        ExperimentError,
        AnimationError,
    ) as error:
        print(f"fms-bench: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:  # a file that cannot be read or written: finished runs are kept
        print(f"fms-bench: error: {_os_error(error)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("fms-bench: interrupted; finished runs are kept", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
