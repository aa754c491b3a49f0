"""``fms-bench suite``: every dispatcher on every suite scenario, and the leaderboard.

What runs is planned by :mod:`fms_bench.suite` (training, then the held-out runs); this module
chooses the dispatchers, checks the command line and runs the two stages into ``OUT/train``
and ``OUT/eval``, then writes the leaderboard and the report.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

import testbeds
from dispatchers import registered, resolve
from dispatchers.registry import DEEP_LEARNERS
from fms.scenario import Scenario, suite_scenarios
from fms_bench.cli.checks import (
    check_executor,
    check_writable,
    dispatcher_recipes,
    load_scenarios,
    plugin_health,
    refuse_changed_runs,
)
from fms_bench.cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, UsageError
from fms_bench.cli.execute import run_context
from fms_bench.cli.owned import Writes
from fms_bench.executors import make_executor
from fms_bench.ownership import refuse_other_command
from fms_bench.runner import DispatcherRecipe, RunSpec
from fms_bench.suite import (
    DEFAULT_HORIZON_S,
    DEFAULT_SEEDS,
    DEFAULT_TRAIN_HORIZON_S,
    LEADERBOARD_MD,
    LEADERBOARD_RUNS,
    QUICK,
    SuitePlan,
    evaluation_specs,
    leaderboard_rows,
    plan,
    refusals,
    refused_rows,
    untrained_rows,
)
from fms_bench.sweep import holds_results, is_complete, run_sweep
from fms_bench.workspace import write_atomic
from reports import ReportError, build_report
from reports.leaderboard import leaderboard_markdown, write_runs_csv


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
            if spec.family == "plugin" and plugin_health(spec).startswith("BROKEN"):
                print(f"fms-bench: warning: leaving out {plugin_health(spec)}", file=sys.stderr)
                continue
            if spec.id in NAMED_ONLY:
                continue  # your policy, or the deep extra and minutes of training a run
            if getattr(spec.load(), "testbed", testbeds.DEFAULT) != testbeds.DEFAULT:
                continue  # a controller of another testbed (the taxi's, the trash task's)
            names.append(spec.id)
    args.dispatcher = list(dict.fromkeys(names))
    args.save_policy = args.load_policy = None
    args.evaluation = False
    recipes = dispatcher_recipes(args, trains=True)
    return recipes, {recipe.id: resolve(recipe.id).family for recipe in recipes}


def _sweep_into(
    args: argparse.Namespace, specs: Sequence[RunSpec], out: Path, what: str
) -> tuple[int, list[tuple[str, str]]]:
    """Run one stage of the suite; (exit code so far, failed runs)."""
    if args.resume:
        refuse_changed_runs(specs, out)
    elif holds_results(out):
        raise UsageError(
            f"--out {out.parent} already holds results; add --resume to complete that suite, "
            "or choose another --out"
        )
    check_writable(out, "--out")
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


def _check_owned(
    args: argparse.Namespace,
    out: Path,
    suite: SuitePlan,
    scenarios: Sequence[Scenario],
    recipes: Sequence[DispatcherRecipe],
    refused: dict[tuple[str, str], str],
) -> None:
    """Before any run: refuse a folder another command made, a stage already holding results
    without ``--resume``, and any file the suite would replace that fms-bench did not write;
    then claim every path in the suite folder's record."""
    refuse_other_command(out, "suite")
    stages = [out / "train", out / "eval"] if suite.train else [out / "eval"]
    if not args.resume and any(holds_results(stage) for stage in stages):
        raise UsageError(
            f"--out {out} already holds results; add --resume to complete that suite, "
            "or choose another --out"
        )
    writes = Writes(out, "suite")
    writes.add([LEADERBOARD_MD, LEADERBOARD_RUNS])
    if suite.train:
        train = out / "train"
        todo = [spec for spec in suite.train if not (args.resume and is_complete(spec, train))]
        writes.sweep(train, suite.train, todo, report=False)
    # Every held-out run the evaluation may make (a learner's only if its training succeeds).
    held_out = [
        RunSpec(scenario=scenario, dispatcher=recipe, seed=seed, horizon_s=suite.horizon_s)
        for scenario in scenarios
        for recipe in recipes
        if (scenario.name, recipe.id) not in refused
        for seed in suite.held_out
    ]
    writes.sweep(out / "eval", held_out, held_out, report=not args.no_report)
    writes.check(args)
    check_writable(out, "--out")
    writes.claim()


NAMED_ONLY = ("policy-v0", *DEEP_LEARNERS)
"""Dispatchers the suite runs only when ``--dispatcher`` names them: ``policy-v0`` needs a
policy of yours, the deep-RL baselines the ``deep`` extra and minutes of training a run."""


def command_suite(args: argparse.Namespace, command_line: Sequence[str]) -> int:
    """Run the suite into ``--out`` (default ``runs/suite-<timestamp>``); ``command_line``
    goes into each run's provenance."""
    check_executor(args)
    names = args.scenario or suite_scenarios()
    if not names:
        raise UsageError("no built-in scenario has suite = true; name scenarios with --scenario")
    scenarios = load_scenarios(names)
    for scenario in scenarios:
        testbed = testbeds.of(scenario).name
        if testbed != testbeds.DEFAULT:
            raise UsageError(
                f"scenario {scenario.name!r} is a {testbed} scenario; the suite and its "
                "leaderboard score the plant's scenarios (run it with fms-bench run)"
            )
    recipes, families = _suite_recipes(args)
    seeds = args.seeds or (QUICK["seeds"] if args.quick else DEFAULT_SEEDS)
    horizon = args.horizon or (QUICK["horizon_s"] if args.quick else DEFAULT_HORIZON_S)
    train_horizon = args.train_horizon or (
        QUICK["train_horizon_s"] if args.quick else DEFAULT_TRAIN_HORIZON_S
    )
    out: Path = args.out or Path("runs") / datetime.now().strftime("suite-%Y%m%d-%H%M%S")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    context = run_context(args, command_line)
    refused = refusals(scenarios, recipes)
    if len(refused) == len(scenarios) * len(recipes):
        raise UsageError(
            "nothing to run: every dispatcher refuses every scenario ("
            + "; ".join(f"{d} refuses {n}: {m}" for (n, d), m in refused.items())
            + ")"
        )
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
    _check_owned(args, out, suite, scenarios, recipes, refused)
    for (name, dispatcher), message in refused.items():
        if not args.quiet:
            print(f"fms-bench: {dispatcher} refuses {name}: {message}", file=sys.stderr)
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
