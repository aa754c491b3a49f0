"""``fms-bench evaluate``: a train sweep's policies frozen on held-out seeds, beside the rules.

What runs is planned by :mod:`fms_bench.evaluation`; this module checks the command line, the
train sweep and every policy file before any run, and runs the plan (``protocol.json`` first).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fms_bench import evaluation
from fms_bench.cli.checks import (
    check_baseline,
    check_executor,
    check_fits,
    check_horizon_unit,
    check_one_seed_option,
    check_policy,
    load_scenarios,
    output_dir,
)
from fms_bench.cli.errors import UsageError
from fms_bench.cli.execute import execute, run_context
from fms_bench.protocol import PROTOCOL_FILE, TRAINED_POLICY, find_trained
from fms_bench.runner import DispatcherRecipe
from fms_bench.settings import parse_set
from fms_bench.workspace import to_json


def command_evaluate(args: argparse.Namespace, command_line: Sequence[str]) -> int:
    """Evaluate the policies under ``args.dir`` into ``--out`` (default ``DIR/eval``);
    ``command_line`` goes into each run's provenance."""
    if not args.dir.is_dir():
        raise UsageError(f"{args.dir}: no such directory (the --out of fms-bench train)")
    trained = find_trained(args.dir)
    if not trained:
        raise UsageError(
            f"{args.dir}: no trained policies (no run directory with summary.json and "
            f"{TRAINED_POLICY}); train first with fms-bench train --out {args.dir}"
        )
    check_executor(args)
    check_one_seed_option(args)
    held = evaluation.held_out_seeds(
        trained,
        seeds=args.seed,
        count=args.seeds,
        allow_overlap=args.allow_seed_overlap,
        training_dir=args.dir,
    )
    horizon = evaluation.evaluation_horizon(trained, args.horizon, args.dir)
    chosen = load_scenarios([args.scenario])[0] if args.scenario is not None else None
    settings = [parse_set(text) for text in args.settings]
    evaluated = [chosen] if chosen is not None else [run.scenario for run in trained]
    for scenario in evaluated:
        check_horizon_unit(scenario, horizon)  # a taxi or trash run counts whole steps
    rules = evaluation.evaluation_rules(evaluated, args.rule)
    check_baseline(args, evaluation.evaluated_ids(evaluation.trained_groups(trained), rules))
    out = args.out or args.dir / "eval"
    if out.resolve() == args.dir.resolve():
        # Held-out runs among the training runs would share results.csv and the report,
        # where a dispatcher's online and frozen runs read as one row of more seeds.
        raise UsageError(
            f"--out {out} is the training folder {args.dir}: the held-out runs go beside the "
            f"training runs, never among them; choose another --out (default: {args.dir}/eval)"
        )
    out = output_dir(args, default=out)
    context = run_context(args, command_line)
    checked: set[tuple[str, Path]] = set()

    def check(recipe: DispatcherRecipe, policy: Path, scenario: Any) -> None:
        check_policy(
            recipe,
            policy,
            scenario,
            checked,
            allow_other_scenario=args.allow_other_scenario,
            label="",
        )

    planned = evaluation.plan(
        trained,
        held_out=held,
        horizon_s=horizon,
        rules=rules,
        rule_names=args.rule,
        scenario=chosen,
        settings=settings,
        context=context,
        training_dir=args.dir,
        debug=args.debug,
        allow_other_scenario=args.allow_other_scenario,
        check_policy=check,
    )
    # Every (scenario, dispatcher with its settings) bound once, as run and train do: a
    # setting the plant refuses (an exploration table naming no subtask, say) is one line.
    pairs = {(spec.scenario.name, spec.recipe.id): spec for spec in planned.specs}
    for spec in pairs.values():
        check_fits([spec.scenario], [spec.recipe])
    protocol = to_json(evaluation.protocol_record(planned, args.dir, out))
    return execute(args, planned.specs, out, context, records={PROTOCOL_FILE: protocol})
