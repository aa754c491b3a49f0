"""The plan of ``fms-bench evaluate``: which trained policies, on which held-out seeds, beside
which rules.

A train sweep's finished runs (:func:`fms_bench.protocol.find_trained`) are grouped by
scenario and dispatcher. Each group is evaluated frozen on the held-out seeds (1001 upward by
default, disjoint from the training seeds), the j-th held-out seed by the policy of the j-th
training seed (:func:`fms_bench.protocol.pair_policies`); the rules run on the same seeds
(common random numbers). The command (:mod:`fms_bench.cli.commands.evaluate`) checks the
command line and the policy files, and runs the plan's specs; the plan itself reads no file,
so it can be tested on made-up trained runs. ``fms-bench suite`` has its own plan, in
:mod:`fms_bench.suite`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import testbeds
from dispatchers import resolve
from dispatchers.registry import INDUSTRIAL_RULES
from fms_bench.protocol import HELD_OUT_START, TrainedRun, pair_policies
from fms_bench.runner import DispatcherRecipe, RunContext, RunSpec
from fms_bench.settings import Setting, kwargs_for, merge, validate
from user_errors import UserError

PolicyCheck = Callable[[DispatcherRecipe, Path, Any], None]
"""Called with (recipe, policy file, scenario) for each frozen run as it is planned."""


class EvaluationError(UserError):
    """A train sweep that cannot be evaluated as asked: held-out seeds that were training
    seeds, policies of several horizons and no horizon given, two scenarios of one name."""


@dataclass(frozen=True)
class EvaluationPlan:
    """The runs of an evaluation and what ``protocol.json`` records of them.

    Attributes:
        specs: the frozen runs, group by group, then the rules' runs, scenario by scenario.
        training_seeds: the seeds the policies trained on, sorted.
        held_out: the evaluation seeds.
        horizon_s: the horizon of every run.
        rules: the rules run beside the policies (every scenario's, once each).
        pairing: ``"<scenario>/<dispatcher id>"`` -> held-out seed (as a string) -> the
            training seed whose policy evaluates it.
    """

    specs: list[RunSpec]
    training_seeds: list[int]
    held_out: list[int]
    horizon_s: float
    rules: list[DispatcherRecipe]
    pairing: dict[str, dict[str, int]]


def trained_groups(trained: Sequence[TrainedRun]) -> dict[tuple[str, str], list[TrainedRun]]:
    """(scenario name, dispatcher id) -> its trained runs, in the order of ``trained``."""
    groups: dict[tuple[str, str], list[TrainedRun]] = {}
    for run in trained:
        groups.setdefault((run.scenario.name, run.dispatcher), []).append(run)
    return groups


def held_out_seeds(
    trained: Sequence[TrainedRun],
    *,
    seeds: Sequence[int] | None,
    count: int | None,
    allow_overlap: bool,
    training_dir: Path,
) -> list[int]:
    """The held-out seeds: ``seeds`` if given (once each), else ``count`` of them (default:
    as many as the largest group's training seeds) from ``HELD_OUT_START``.

    Raises:
        EvaluationError: a held-out seed was a training seed and ``allow_overlap`` is false.
    """
    if seeds:
        held = list(dict.fromkeys(seeds))
    else:
        sizes = {key: len(runs) for key, runs in trained_groups(trained).items()}
        n = count if count is not None else max(sizes.values())
        held = list(range(HELD_OUT_START, HELD_OUT_START + n))
    training = sorted({run.seed for run in trained})
    overlap = sorted(set(held) & set(training))
    if overlap and not allow_overlap:
        raise EvaluationError(
            f"held-out seed(s) {', '.join(map(str, overlap))} were training seeds of "
            f"{training_dir} ({', '.join(map(str, training))}); choose disjoint seeds (default "
            f"{HELD_OUT_START} upward) or add --allow-seed-overlap"
        )
    return held


def evaluation_horizon(
    trained: Sequence[TrainedRun], horizon_s: float | None, training_dir: Path
) -> float:
    """``horizon_s`` if given, else the training horizon.

    Raises:
        EvaluationError: no horizon given and the policies trained for several.
    """
    horizons = sorted({run.horizon_s for run in trained})
    if horizon_s is None and len(horizons) > 1:
        raise EvaluationError(
            f"{training_dir}: the policies trained for different horizons "
            f"({', '.join(f'{h:g}' for h in horizons)} s); give --horizon"
        )
    return horizon_s if horizon_s is not None else horizons[0]


def rules_for(scenario: Any, names: Sequence[str] | None) -> list[DispatcherRecipe]:
    """The rules run on ``scenario``: ``names`` if given, else its testbed's own baselines
    (the plant's: the industrial rules), once each."""
    chosen = names or testbeds.of(scenario).baselines or INDUSTRIAL_RULES
    for name in chosen:
        spec = resolve(name)
        learns = spec.family == "learner" or hasattr(spec.load(), "save_policy")
        if learns:  # it would learn online on the held-out seeds, beside frozen learners
            raise EvaluationError(
                f"--rule {spec.id}: a learner, not a rule; evaluate runs a learner frozen "
                "from its training folder (train it with fms-bench train)"
            )
    return list({r.id: r for r in (DispatcherRecipe.resolve(n) for n in chosen)}.values())


def evaluation_rules(
    scenarios: Sequence[Any], names: Sequence[str] | None
) -> list[DispatcherRecipe]:
    """Every rule run on any of ``scenarios``, once each, each built once against the
    scenarios it runs on, so a rule that cannot run there fails before any run."""
    rules = list({r.id: r for s in scenarios for r in rules_for(s, names)}.values())
    for rule in rules:
        validate(rule, (), [s for s in scenarios if rule in rules_for(s, names)])
    return rules


def evaluated_ids(
    groups: dict[tuple[str, str], list[TrainedRun]], rules: Sequence[DispatcherRecipe]
) -> list[str]:
    """The dispatcher ids of an evaluation: the trained ones, then the rules."""
    return [*dict.fromkeys(dispatcher for _, dispatcher in groups), *(r.id for r in rules)]


def plan(
    trained: Sequence[TrainedRun],
    *,
    held_out: Sequence[int],
    horizon_s: float,
    rules: Sequence[DispatcherRecipe],
    rule_names: Sequence[str] | None,
    scenario: Any | None,
    settings: Sequence[Setting],
    context: RunContext,
    training_dir: Path,
    debug: bool = False,
    allow_other_scenario: bool = False,
    check_policy: PolicyCheck | None = None,
) -> EvaluationPlan:
    """The runs of an evaluation of ``trained`` on ``held_out``.

    Each group of trained runs runs frozen on ``scenario``, or on the scenario it trained on,
    with its training settings and ``settings`` on top; ``rule_names`` (or each scenario's
    baselines) run as they are on every scenario evaluated. ``rules`` is what
    :func:`evaluation_rules` gave for these scenarios. ``check_policy``, if given, checks
    each frozen run's policy file as the run is planned, so the first mistake found is the
    one reported.

    Raises:
        EvaluationError: two different scenarios trained on share a name.
    """
    specs: list[RunSpec] = []
    scenarios: dict[str, Any] = {}
    pairing: dict[str, dict[str, int]] = {}
    held = list(held_out)
    for (_, dispatcher), runs in trained_groups(trained).items():
        evaluated = scenario if scenario is not None else runs[0].scenario
        if scenarios.get(evaluated.name, evaluated) != evaluated:
            raise EvaluationError(
                f"{training_dir}: two different scenarios are named {evaluated.name!r}; "
                "evaluate them separately with --scenario"
            )
        scenarios[evaluated.name] = evaluated
        overrides = kwargs_for(dispatcher, [], settings)
        recipe = DispatcherRecipe.resolve(dispatcher, merge(runs[0].kwargs, overrides))
        # Against the controller of its own testbed, as a run that loads a policy frozen.
        validate(recipe, ("load", "eval"), [evaluated])
        pairs = pair_policies(runs, held)
        pairing[f"{evaluated.name}/{recipe.id}"] = {str(s): run.seed for s, run in pairs.items()}
        for seed, run in pairs.items():
            recipe = DispatcherRecipe.resolve(dispatcher, merge(run.kwargs, overrides))
            if check_policy is not None:
                check_policy(recipe, run.policy, evaluated)
            specs.append(
                RunSpec(
                    scenario=evaluated,
                    dispatcher=recipe,
                    seed=seed,
                    horizon_s=horizon_s,
                    debug=debug,
                    load_policy=run.policy,
                    evaluation=True,
                    allow_other_scenario=allow_other_scenario,
                    context=context,
                )
            )
    for evaluated in scenarios.values():
        for rule in rules_for(evaluated, rule_names):
            for seed in held:
                specs.append(
                    RunSpec(
                        scenario=evaluated,
                        dispatcher=rule,
                        seed=seed,
                        horizon_s=horizon_s,
                        debug=debug,
                        context=context,
                    )
                )
    return EvaluationPlan(
        specs=specs,
        training_seeds=sorted({run.seed for run in trained}),
        held_out=held,
        horizon_s=horizon_s,
        rules=list(rules),
        pairing=pairing,
    )


def protocol_record(evaluation: EvaluationPlan, training_dir: Path, out: Path) -> dict[str, Any]:
    """What ``protocol.json`` in ``out`` records of the evaluation, for the report: the train
    sweep (relative to ``out``), the seeds on both sides, the horizon, the pairing, the rules."""
    return {
        "training_dir": os.path.relpath(training_dir.resolve(), out.resolve()),
        "training_seeds": evaluation.training_seeds,
        "held_out_seeds": evaluation.held_out,
        "horizon_s": evaluation.horizon_s,
        "pairing": evaluation.pairing,
        "rules": [rule.id for rule in evaluation.rules],
    }
