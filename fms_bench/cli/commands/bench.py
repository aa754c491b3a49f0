"""``fms-bench bench`` and ``bench-sweep``: the model's speed, and a sweep's speed-ups.

``bench`` times one run against bare SimPy (and, with ``--trace``, traced), then the suite
scenarios' speeds; ``bench-sweep`` times one sweep on each executor and worker count.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import testbeds
from dispatchers import resolve
from fms.layout import load_layout
from fms.metrics import ceiling
from fms.scenario import load_scenario, suite_scenarios
from fms_bench import compiled, instructions
from fms_bench.bench import (
    PROTOCOL_HORIZON_S,
    PROTOCOL_SCENARIO,
    run_bench,
    run_trace_bench,
    time_sweep,
)
from fms_bench.cli.checks import load_scenarios
from fms_bench.cli.errors import UsageError
from fms_bench.executors import DASK_MISSING, dask_available
from fms_bench.runner import DispatcherRecipe, RunSpec, check_traceable
from fms_bench.settings import validate

BENCHMARKS = {"taxi": "python -m testbeds.taxi.bench"}
"""Another testbed's own benchmark, named where the plant's refuses its scenario."""


def _plant_only(command: str, scenario: Any, dispatchers: Sequence[str]) -> None:
    """Refuse, in one line, what the plant's benchmarks cannot measure: another testbed's
    scenario, or a dispatcher that does not run on the plant."""
    testbed = testbeds.of(scenario).name
    if testbed != testbeds.DEFAULT:
        other = BENCHMARKS.get(testbed)
        hint = f" (its benchmark: {other})" if other else ""
        raise UsageError(
            f"{command} times the plant model; scenario {scenario.name!r} is a {testbed} "
            f"scenario{hint}"
        )
    for name in dispatchers:
        validate(DispatcherRecipe.resolve(name), scenarios=[scenario])


def command_bench(args: argparse.Namespace) -> int:
    """Print the speeds of one run (best of ``--repeat``) and of the suite scenarios."""
    protocol = args.workload == "protocol"
    # The protocol's workload: its training scenario and horizon unless others are given,
    # one repeat (a run is long), and no suite table (the suite is timed at the run's length).
    if args.scenario is None:
        args.scenario = PROTOCOL_SCENARIO if protocol else "paper"
    if args.horizon is None:
        args.horizon = PROTOCOL_HORIZON_S if protocol else 20_000.0
    if args.repeat is None:
        args.repeat = 1 if protocol else 3
    if protocol:
        args.no_suite = True
    scenario = load_scenarios([args.scenario])[0]
    if args.repeat < 1:
        raise UsageError(f"--repeat must be >= 1 (got {args.repeat})")
    _plant_only("bench", scenario, [args.dispatcher])
    if args.instructions and not instructions.available():
        raise UsageError(instructions.VALGRIND_MISSING)
    bound = ceiling(scenario, load_layout(scenario.layout))
    result = run_bench(
        scenario,
        dispatcher=args.dispatcher,
        seed=args.seed,
        horizon_s=args.horizon,
        repeat=args.repeat,
        train=protocol,
    )
    print(
        f"scenario {scenario.name}, dispatcher {resolve(args.dispatcher).id}, seed {args.seed}, "
        f"{args.horizon:g} simulated s (ceiling {bound.per_min:.3f}/min), best of {args.repeat}"
    )
    print(f"hot modules:                 {compiled.describe()}")
    if protocol:
        print("workload: the protocol's training run (periodic planning and the final one timed)")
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
    if args.instructions:
        print("instructions (callgrind), set-up subtracted, counting ...", flush=True)
        counts = instructions.count(
            args.scenario,
            dispatcher=args.dispatcher,
            seed=args.seed,
            horizon_s=args.horizon,
            train=protocol,
        )
        print(f"  per primitive action:      {counts.per_action:,.0f}")
        print(f"  per bare SimPy event:      {counts.per_bare_event:,.0f}")
        print(f"  cost per action / bare event, in instructions: {counts.ratio:.2f}")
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


def command_bench_sweep(args: argparse.Namespace) -> int:
    """Time one sweep on each executor and worker count asked for; print the speed-ups."""
    scenario = load_scenarios([args.scenario])[0]
    names = args.dispatcher or ["fcfs", "hqf", "nsf", "mroqs"]
    _plant_only("bench-sweep", scenario, names)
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
