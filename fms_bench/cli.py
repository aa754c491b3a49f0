"""The ``fms-bench`` command line: ``list``, ``run`` and ``bench``.

A user's mistake (unknown scenario or dispatcher, bad TOML, bad value) gets one line on
stderr and exit code 2, before any run starts; runs already finished keep their files.
"""

from __future__ import annotations

import argparse
import sys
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
from fms_bench.bench import run_bench
from fms_bench.runner import RunSpec, execute
from fms_bench.workspace import RESULT_COLUMNS, to_csv, write_atomic

EXIT_USAGE = 2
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
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {text})")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fms-bench",
        description="Benchmark AGV dispatchers on a simulated flexible manufacturing system.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    commands.add_parser("list", help="list the built-in scenarios and registered dispatchers")

    run = commands.add_parser("run", help="run dispatchers on scenarios and write the results")
    run.add_argument(
        "--scenario",
        action="append",
        metavar="NAME|FILE",
        help="built-in scenario or a TOML file; repeatable (default: paper)",
    )
    run.add_argument(
        "--dispatcher",
        action="append",
        metavar="ID",
        help="dispatcher id or name; repeatable (default: every industrial rule)",
    )
    run.add_argument(
        "--seed", action="append", type=_seed, metavar="N", help="seed; repeatable (default: 1)"
    )
    run.add_argument(
        "--horizon",
        type=_positive_float,
        default=20_000.0,
        metavar="SECONDS",
        help="simulated seconds per run (default: 20000)",
    )
    run.add_argument(
        "--out", type=Path, metavar="DIR", help="output directory (default: runs/<timestamp>)"
    )
    run.add_argument(
        "--debug", action="store_true", help="check the plant's invariants after every event"
    )

    bench = commands.add_parser("bench", help="measure the model's speed against bare SimPy")
    bench.add_argument("--scenario", default="paper", metavar="NAME|FILE")
    bench.add_argument("--dispatcher", default="nsf", metavar="ID")
    bench.add_argument("--seed", type=_seed, default=1, metavar="N")
    bench.add_argument("--horizon", type=_positive_float, default=20_000.0, metavar="SECONDS")
    bench.add_argument("--repeat", type=int, default=3, metavar="N", help="best of N (default 3)")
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


def _command_run(args: argparse.Namespace) -> int:
    scenarios = _load_scenarios(args.scenario or ["paper"])
    dispatchers = [resolve(name).id for name in (args.dispatcher or INDUSTRIAL_RULES)]
    dispatchers = list(dict.fromkeys(dispatchers))
    seeds = list(dict.fromkeys(args.seed or [1]))
    out = args.out or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
    specs = [
        RunSpec(scenario=s, dispatcher=d, seed=seed, horizon_s=args.horizon, debug=args.debug)
        for s in scenarios
        for d in dispatchers
        for seed in seeds
    ]
    rows: list[dict[str, Any]] = []
    print(f"fms-bench: {len(specs)} run(s) into {out}", file=sys.stderr)
    start = time.perf_counter()
    try:
        for index, spec in enumerate(specs, 1):
            row = execute(spec, out)
            rows.append(row)
            print(
                f"[{index}/{len(specs)}] {spec.scenario.name} {row['dispatcher']} "
                f"seed {spec.seed}: "
                f"{row['throughput_per_min']:.3f}/min in {row['wall_s']:.1f} s",
                file=sys.stderr,
            )
    finally:
        if rows:
            write_atomic(
                out / "results.csv",
                to_csv(RESULT_COLUMNS, ([row[c] for c in RESULT_COLUMNS] for row in rows)),
            )
    print(_format_table(rows))
    print(
        f"{len(rows)} run(s) in {time.perf_counter() - start:.1f} s; results: {out / 'results.csv'}"
    )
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
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fms-bench`` console script; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "list":
            return _command_list()
        if args.command == "run":
            return _command_run(args)
        return _command_bench(args)
    except (*USER_ERRORS, UsageError) as error:
        print(f"fms-bench: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("fms-bench: interrupted; finished runs are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
