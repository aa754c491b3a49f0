"""The plan of ``fms-bench evaluate``, on made-up trained runs: no file is read or written."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

from fms.scenario import load_scenario
from fms_bench import evaluation
from fms_bench.evaluation import EvaluationError
from fms_bench.protocol import HELD_OUT_START, TrainedRun
from fms_bench.runner import DispatcherRecipe, RunContext
from fms_bench.settings import parse_set

TRAIN = Path("train")
SLOW = load_scenario("paper-slow")


def _trained(
    seeds: list[int],
    *,
    dispatcher: str = "coop-hrl-v0",
    horizon_s: float = 400.0,
    scenario: Any = SLOW,
) -> list[TrainedRun]:
    return [
        TrainedRun(
            directory=TRAIN / scenario.name / dispatcher / f"seed-{seed}",
            scenario=scenario,
            dispatcher=dispatcher,
            kwargs={"mode": "coop"} if dispatcher == "coop-hrl-v0" else {},
            seed=seed,
            horizon_s=horizon_s,
            policy=TRAIN / scenario.name / dispatcher / f"seed-{seed}" / "policy.npz",
        )
        for seed in seeds
    ]


def _held(trained: list[TrainedRun], **options: Any) -> list[int]:
    settings: dict[str, Any] = {"seeds": None, "count": None, "allow_overlap": False}
    return evaluation.held_out_seeds(trained, **{**settings, **options}, training_dir=TRAIN)


def test_the_held_out_seeds_are_as_many_as_the_largest_groups_training_seeds() -> None:
    trained = [*_trained([1, 2, 3]), *_trained([1], dispatcher="flat-q-v0")]
    assert _held(trained) == [HELD_OUT_START, HELD_OUT_START + 1, HELD_OUT_START + 2]
    assert _held(trained, count=1) == [HELD_OUT_START]
    assert _held(trained, seeds=[7, 5, 7]) == [7, 5]


def test_a_held_out_seed_that_was_a_training_seed_is_refused_unless_allowed() -> None:
    trained = _trained([1, 2])
    with pytest.raises(EvaluationError, match=r"held-out seed\(s\) 2 were training seeds of"):
        _held(trained, seeds=[2, 3])
    assert _held(trained, seeds=[2, 3], allow_overlap=True) == [2, 3]


def test_the_horizon_is_the_training_horizon_unless_the_policies_differ() -> None:
    assert evaluation.evaluation_horizon(_trained([1, 2]), None, TRAIN) == 400.0
    mixed = [*_trained([1]), *_trained([2], horizon_s=800.0)]
    with pytest.raises(EvaluationError, match=r"different horizons \(400, 800 s\); give"):
        evaluation.evaluation_horizon(mixed, None, TRAIN)
    assert evaluation.evaluation_horizon(mixed, 100.0, TRAIN) == 100.0


def _plan(trained: list[TrainedRun], held: list[int], **options: Any) -> evaluation.EvaluationPlan:
    scenarios = [options.get("scenario") or run.scenario for run in trained]
    rules = evaluation.evaluation_rules(scenarios, options.get("rule_names"))
    settings: dict[str, Any] = {
        "rule_names": None,
        "scenario": None,
        "settings": [],
        "context": RunContext(),
        "training_dir": TRAIN,
    }
    return evaluation.plan(
        trained, held_out=held, horizon_s=300.0, rules=rules, **{**settings, **options}
    )


def test_each_held_out_seed_gets_its_paired_policy_frozen_and_the_rules_the_same_seeds() -> None:
    held = [1001, 1002, 1003]
    planned = _plan(_trained([2, 1]), held, rule_names=["fcfs", "nsf"])
    frozen = [spec for spec in planned.specs if spec.evaluation]
    # The j-th held-out seed, the j-th training seed's policy (sorted), cycling.
    assert [(spec.seed, spec.load_policy) for spec in frozen] == [
        (1001, TRAIN / "paper-slow/coop-hrl-v0/seed-1/policy.npz"),
        (1002, TRAIN / "paper-slow/coop-hrl-v0/seed-2/policy.npz"),
        (1003, TRAIN / "paper-slow/coop-hrl-v0/seed-1/policy.npz"),
    ]
    assert planned.pairing == {"paper-slow/coop-hrl-v0": {"1001": 1, "1002": 2, "1003": 1}}
    rules = [(spec.recipe.id, spec.seed) for spec in planned.specs if not spec.evaluation]
    assert rules == [(rule, seed) for rule in ("fcfs-v0", "nsf-v0") for seed in held]
    assert {spec.horizon_s for spec in planned.specs} == {300.0}
    assert evaluation.protocol_record(planned, TRAIN, TRAIN / "eval") == {
        "training_dir": "..",
        "training_seeds": [1, 2],
        "held_out_seeds": held,
        "horizon_s": 300.0,
        "pairing": planned.pairing,
        "rules": ["fcfs-v0", "nsf-v0"],
    }


def test_the_settings_go_on_top_of_the_training_settings() -> None:
    settings = [parse_set("coop-hrl:evaluation_epsilon=0.01")]
    planned = _plan(_trained([1]), [1001], rule_names=["fcfs"], settings=settings)
    frozen = next(spec for spec in planned.specs if spec.evaluation)
    assert dict(frozen.recipe.kwargs) == {"mode": "coop", "evaluation_epsilon": 0.01}


def test_two_different_scenarios_of_one_name_are_refused() -> None:
    other = dataclasses.replace(SLOW, description="another plant of the same name")
    trained = [*_trained([1]), *_trained([1], dispatcher="flat-q-v0", scenario=other)]
    with pytest.raises(EvaluationError, match="two different scenarios are named 'paper-slow'"):
        _plan(trained, [1001], rule_names=["fcfs"])


def test_each_frozen_runs_policy_is_checked_as_it_is_planned() -> None:
    checked: list[tuple[str, Path]] = []

    def check(recipe: DispatcherRecipe, policy: Path, scenario: Any) -> None:
        checked.append((recipe.id, policy))

    planned = _plan(_trained([1, 2]), [1001, 1002], rule_names=["fcfs"], check_policy=check)
    assert checked == [(spec.recipe.id, spec.load_policy) for spec in planned.specs[:2]]
