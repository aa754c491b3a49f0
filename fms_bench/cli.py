"""The ``fms-bench`` command line: ``list``, ``run``, ``report``, ``animate``, ``bench``,
``bench-sweep``.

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

from dispatchers import UnknownDispatcherError, registered, resolve
from dispatchers.registry import INDUSTRIAL_RULES
from fms.layout import LayoutError, load_layout
from fms.metrics import ceiling
from fms.scenario import Scenario, ScenarioError, builtin_scenarios, load_scenario
from fms_bench.bench import run_bench, run_trace_bench, time_sweep
from fms_bench.executors import (
    DASK_MISSING,
    ExecutorUnavailable,
    dask_available,
    make_executor,
)
from fms_bench.runner import DispatcherRecipe, RunContext, RunSpec
from fms_bench.settings import SettingsError, kwargs_for, load_config, parse_set, validate
from fms_bench.sweep import RESULTS, holds_results, is_complete, run_sweep
from fms_bench.workspace import git_commit
from reports import ReportError, build_report
from reports.animation import AnimationError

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
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (got {text})")
    return value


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
    what = run.add_argument_group("what to run")
    what.add_argument(
        "--scenario",
        action="append",
        metavar="NAME|FILE",
        help="built-in scenario or a TOML file; repeatable (default: paper)",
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
        default=20_000.0,
        metavar="SECONDS",
        help="simulated seconds per run (default: 20000)",
    )
    what.add_argument(
        "--debug", action="store_true", help="check the plant's invariants after every event"
    )
    what.add_argument(
        "--trace",
        action="store_true",
        help="record AGV positions, loads and buffer levels at every event into each run's "
        "trace.npz (for fms-bench animate)",
    )
    where = run.add_argument_group("where and how")
    where.add_argument(
        "--out", type=Path, metavar="DIR", help="output directory (default: runs/<timestamp>)"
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
    learn = run.add_argument_group("dispatcher settings and policies")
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
    report = run.add_argument_group("report")
    report.add_argument(
        "--no-report", action="store_true", help="do not write the report at the end"
    )
    report.add_argument(
        "--baseline",
        metavar="NAME",
        help="dispatcher the others are compared with, pairwise over common seeds "
        "(default: nsf if present, else the first dispatcher)",
    )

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
    return parser


def _load_scenarios(sources: Sequence[str]) -> list[Scenario]:
    scenarios = [load_scenario(source) for source in sources]
    seen: dict[str, str] = {}
    for source, scenario in zip(sources, scenarios, strict=True):
        if scenario.name in seen and seen[scenario.name] != source:
            raise UsageError(
                f"scenarios {seen[scenario.name]!r} and {source!r} are both named "
                f"{scenario.name!r}; give one of them another name"
            )
        seen[scenario.name] = source
        load_layout(scenario.layout)  # a bad layout file fails now, not mid-sweep
    return list({scenario.name: scenario for scenario in scenarios}.values())


def _command_list() -> int:
    print("scenarios:")
    for name in builtin_scenarios():
        scenario = load_scenario(name)
        print(
            f"  {name:<14} {scenario.description.splitlines()[0] if scenario.description else ''}"
        )
    print("dispatchers:")
    for spec in registered():
        print(f"  {spec.id:<14} {spec.family:<8} {spec.summary}")
    return 0


def _format_table(rows: list[dict[str, Any]]) -> str:
    header = (
        "scenario",
        "dispatcher",
        "seed",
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
                (row["scenario"], row["dispatcher"], str(row["seed"]), "failed", "", "", "", "")
            )
            continue
        lines.append(
            (
                row["scenario"],
                row["dispatcher"],
                str(row["seed"]),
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


def _recipes(args: argparse.Namespace) -> list[DispatcherRecipe]:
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
        validate(recipe, hooks)
    return recipes


def _check_policy(recipe: DispatcherRecipe, path: Path, checked: set[tuple[str, Path]]) -> None:
    """Open a policy file once before the sweep, so a corrupt one stops it with exit 2."""
    if (recipe.id, path) in checked:
        return
    checked.add((recipe.id, path))
    dispatcher: Any = recipe.factory()(**{**recipe.defaults, **recipe.kwargs})
    try:
        dispatcher.load_policy(path)
    except ValueError as error:  # the learners' PolicyError is a ValueError
        raise UsageError(f"--load-policy: {error}") from None


def _command_run(args: argparse.Namespace) -> int:
    seeds = _seeds(args)
    if args.scheduler is not None and args.executor != "dask":
        raise UsageError("--scheduler ADDRESS needs --executor dask")
    if args.executor == "dask" and not dask_available():
        raise UsageError(DASK_MISSING)
    scenarios = _load_scenarios(args.scenario or ["paper"])
    recipes = _recipes(args)
    if args.baseline is not None:
        baseline = resolve(args.baseline).id
        if baseline not in [recipe.id for recipe in recipes]:
            raise UsageError(
                f"--baseline {args.baseline!r} is not in this sweep "
                f"({', '.join(recipe.id for recipe in recipes)})"
            )
    out = args.out or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    if not args.resume and holds_results(out):
        raise UsageError(
            f"--out {out} already holds results; add --resume to complete that sweep "
            "(finished runs are kept), or choose another --out"
        )
    workers = args.workers or os.cpu_count() or 1
    context = RunContext(
        command_line=tuple(["fms-bench", *sys.argv[1:]] if _argv is None else _argv),
        executor=args.executor,
        workers=workers,
        scheduler=args.scheduler,
        git_commit=git_commit(),
    )
    n_runs = len(scenarios) * len(recipes) * len(seeds)
    checked: set[tuple[str, Path]] = set()
    specs = []
    for scenario in scenarios:
        for recipe in recipes:
            for seed in seeds:
                spec = RunSpec(
                    scenario=scenario,
                    dispatcher=recipe,
                    seed=seed,
                    horizon_s=args.horizon,
                    debug=args.debug,
                    evaluation=args.evaluation,
                    trace=args.trace,
                    context=context,
                )
                load = save = None
                if args.load_policy is not None:
                    load = _policy_path(args.load_policy, spec, 1, out)
                    if not load.exists():
                        raise UsageError(f"--load-policy {args.load_policy}: no such file {load}")
                    _check_policy(recipe, load, checked)
                if args.save_policy is not None:
                    save = _policy_path(args.save_policy, spec, n_runs, out)
                specs.append(dataclasses.replace(spec, load_policy=load, save_policy=save))
    todo = [spec for spec in specs if not (args.resume and is_complete(spec, out))]
    executor = make_executor(
        args.executor, workers=workers, n_jobs=max(1, len(todo)), scheduler=args.scheduler
    )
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
        else:
            print(f"report: {path}")
    if result.failed:
        names = "; ".join(f"{name} ({error})" for name, error in result.failed)
        print(
            f"fms-bench: {len(result.failed)} run(s) failed: {names}. Each failed run's "
            "directory has error.json with the traceback.",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


def _row_dir(out: Path, row: dict[str, Any]) -> Path:
    return out / str(row["scenario"]) / str(row["dispatcher"]) / f"seed-{row['seed']}"


def _command_report(args: argparse.Namespace) -> int:
    path = build_report(args.dirs, out=args.out or args.dirs[0], baseline=args.baseline)
    print(f"report: {path}")
    print(f"        {path.with_suffix('.md')}")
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
    return 0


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
        "report": lambda: _command_report(args),
        "animate": lambda: _command_animate(args),
        "bench": lambda: _command_bench(args),
        "bench-sweep": lambda: _command_bench_sweep(args),
    }
    try:
        return commands[args.command]()
    except (
        *USER_ERRORS,
        UsageError,
        SettingsError,
        ReportError,
        ExecutorUnavailable,
        AnimationError,
    ) as error:
        print(f"fms-bench: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("fms-bench: interrupted; finished runs are kept", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
