"""``fms-bench run``: every combination of scenarios, dispatchers and seeds, as one sweep."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from pathlib import Path

from fms_bench.cli.checks import (
    check_baseline,
    check_executor,
    check_fits,
    check_horizon_unit,
    check_policy,
    dispatcher_recipes,
    horizon_of,
    load_scenarios,
    output_dir,
    seeds_of,
)
from fms_bench.cli.errors import UsageError
from fms_bench.cli.execute import execute, run_context
from fms_bench.runner import RunSpec, check_traceable

FIRST_SCENARIOS = ("paper", "paper-fleet")
"""What ``run`` runs when told neither scenarios nor dispatchers: the paper's plant, where
every rule ties at the machines' pace, and a fleet-bound suite scenario, where the rules
differ (the README's first command)."""


def default_scenarios(args: argparse.Namespace) -> list[str]:
    """``FIRST_SCENARIOS`` for a bare ``run`` (no ``--dispatcher``, no policy options);
    otherwise ``paper``, as every other command."""
    bare = args.dispatcher is None and args.load_policy is None and args.save_policy is None
    return list(FIRST_SCENARIOS) if bare else ["paper"]


def policy_path(template: str, spec: RunSpec, n_runs: int, out: Path) -> Path:
    """The policy file of one run: ``{run}`` replaced by the run's name; with several runs
    and no ``{run}``, the file's name in each run directory; else the file itself."""
    if "{run}" in template:
        return Path(template.replace("{run}", spec.name))
    if n_runs > 1:
        return spec.directory(out) / Path(template).name
    return Path(template)


def command_run(args: argparse.Namespace, command_line: Sequence[str]) -> int:
    """Check everything, then run the sweep; ``command_line`` goes into each run's
    provenance."""
    seeds = seeds_of(args)
    check_executor(args)
    scenarios = load_scenarios(args.scenario or default_scenarios(args))
    recipes = dispatcher_recipes(args, scenarios)
    check_fits(scenarios, recipes)
    check_baseline(args, [recipe.id for recipe in recipes])
    out = output_dir(args)
    context = run_context(args, command_line)
    n_runs = len(scenarios) * len(recipes) * len(seeds)
    checked: set[tuple[str, Path]] = set()
    specs = []
    for scenario in scenarios:
        check_horizon_unit(scenario, horizon_of(args, scenario))
        if args.trace:
            check_traceable(scenario)  # another testbed's scenario: refused before any run
        for recipe in recipes:
            for seed in seeds:
                spec = RunSpec(
                    scenario=scenario,
                    dispatcher=recipe,
                    seed=seed,
                    horizon_s=horizon_of(args, scenario),
                    debug=args.debug,
                    evaluation=args.evaluation,
                    allow_other_scenario=args.allow_other_scenario,
                    trace=args.trace,
                    context=context,
                )
                load = save = None
                if args.load_policy is not None:
                    load = policy_path(args.load_policy, spec, 1, out)
                    if not load.exists():
                        raise UsageError(f"--load-policy {args.load_policy}: no such file {load}")
                    check_policy(
                        recipe,
                        load,
                        scenario,
                        checked,
                        allow_other_scenario=args.allow_other_scenario,
                    )
                if args.save_policy is not None:
                    save = policy_path(args.save_policy, spec, n_runs, out)
                specs.append(dataclasses.replace(spec, load_policy=load, save_policy=save))
    return execute(args, specs, out, context)
