"""``fms-bench train``: a sweep of learners with learning on, each run saving its policy."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence

from dispatchers.registry import DEEP_LEARNERS, resolve
from fms_bench.cli.checks import (
    check_baseline,
    check_executor,
    check_fits,
    check_horizon_unit,
    dispatcher_recipes,
    horizon_of,
    load_scenarios,
    output_dir,
    seeds_of,
)
from fms_bench.cli.errors import UsageError
from fms_bench.cli.execute import execute, run_context
from fms_bench.protocol import TRAINED_POLICY
from fms_bench.runner import RunSpec


def command_train(args: argparse.Namespace, command_line: Sequence[str]) -> int:
    """Train every ``--dispatcher`` on every scenario and seed; each run saves its policy as
    ``TRAINED_POLICY`` in its run directory, for ``fms-bench evaluate``."""
    if not args.dispatcher:
        raise UsageError(
            "train needs --dispatcher: the learner(s) to train, e.g. --dispatcher coop-hrl"
        )
    # train is run with every policy saved into its run directory, learning on.
    args.save_policy, args.load_policy, args.evaluation = TRAINED_POLICY, None, False
    seeds = seeds_of(args)
    check_executor(args)
    scenarios = load_scenarios(args.scenario or ["paper"])
    if args.steps is not None:
        # The budget of the learners trained outside the run, as their setting steps.
        args.settings = [*args.settings, f"steps={args.steps}"]
        deep = [resolve(name).id for name in args.dispatcher if resolve(name).id in DEEP_LEARNERS]
        if len(deep) != len(args.dispatcher):
            raise UsageError(
                "--steps is the training budget of the deep-RL baselines "
                f"({', '.join(DEEP_LEARNERS)}); the paper's learners train for --horizon"
            )
    recipes = dispatcher_recipes(args, scenarios)
    check_fits(scenarios, recipes)
    check_baseline(args, [recipe.id for recipe in recipes])
    out = output_dir(args)
    context = run_context(args, command_line)
    specs = []
    for scenario in scenarios:
        check_horizon_unit(scenario, horizon_of(args, scenario))
        for recipe in recipes:
            for seed in seeds:
                spec = RunSpec(
                    scenario=scenario,
                    dispatcher=recipe,
                    seed=seed,
                    horizon_s=horizon_of(args, scenario),
                    debug=args.debug,
                    context=context,
                )
                save = spec.directory(out) / TRAINED_POLICY
                specs.append(dataclasses.replace(spec, save_policy=save))
    return execute(args, specs, out, context)
