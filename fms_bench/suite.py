"""``fms-bench suite``: every dispatcher on every suite scenario, and the leaderboard.

A sweep in two stages into one output directory ``OUT``:

0. each dispatcher is bound to each scenario's plant once: one that refuses a scenario (by
   raising ``ControllerError`` or ``ValueError`` in ``bind``) is not run there and is listed
   on the leaderboard with its message;
1. ``OUT/train/``: each learner (a dispatcher with ``save_policy``, ``load_policy`` and
   ``set_evaluation``) trains on seeds 1..N of each scenario, as ``fms-bench train`` does;
2. ``OUT/eval/``: every dispatcher runs on the held-out seeds 1001..1000+N, the learners
   frozen with the policy of the paired training seed (``fms_bench.protocol``), the rules as
   they are; all on the same seeds (common random numbers).

The leaderboard (``reports.leaderboard``) is made from stage 2: ``OUT/leaderboard-runs.csv``
(one row per run) and ``OUT/leaderboard.md``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from fms.control import ControllerError
from fms.layout import load_layout
from fms.metrics import HIGHER_IS_BETTER, flow_time_bound
from fms.plant import Plant
from fms.scenario import Scenario
from fms_bench.protocol import HELD_OUT_START, TRAINED_POLICY, TrainedRun, pair_policies
from fms_bench.runner import DispatcherRecipe, RunContext, RunSpec
from fms_bench.sweep import row_of
from fms_bench.workspace import normalise_json

DEFAULT_SEEDS = 5
"""Seeds per dispatcher and scenario (training seeds for the learners, held-out for all)."""

DEFAULT_HORIZON_S = 20_000.0
"""Simulated seconds of each evaluation run."""

DEFAULT_TRAIN_HORIZON_S = 100_000.0
"""Simulated seconds of each training run."""

QUICK = {"seeds": 2, "horizon_s": 5_000.0, "train_horizon_s": 5_000.0}
"""``--quick``: fewer seeds and shorter runs, a few minutes on 2 cores."""

PLANT_TESTBED = "plant"
"""The testbed of a scenario or dispatcher that names none: the manufacturing plant."""

LEADERBOARD_RUNS = "leaderboard-runs.csv"
LEADERBOARD_MD = "leaderboard.md"


@dataclass(frozen=True)
class SuitePlan:
    """The runs of a suite.

    Attributes:
        train: the learners' training runs (into ``OUT/train``).
        families: dispatcher id -> ``rule``, ``learner`` or ``plugin``.
        learners: ids of the dispatchers trained and then evaluated frozen.
        seeds: training seeds; the held-out seeds are ``held_out``.
        held_out: evaluation seeds.
        horizon_s: evaluation horizon.
        train_horizon_s: training horizon.
    """

    train: list[RunSpec]
    families: dict[str, str]
    learners: list[str]
    seeds: list[int]
    held_out: list[int]
    horizon_s: float
    train_horizon_s: float


def is_learner(recipe: DispatcherRecipe) -> bool:
    """Whether a dispatcher learns a policy the protocol can save, load and freeze."""
    try:
        instance: Any = recipe.build()
    except Exception:
        return False  # a broken dispatcher runs as it is; its runs record the failure
    return all(
        callable(getattr(instance, method, None))
        for method in ("save_policy", "load_policy", "set_evaluation")
    )


def refusals(
    scenarios: Sequence[Scenario], recipes: Sequence[DispatcherRecipe]
) -> dict[tuple[str, str], str]:
    """(scenario, dispatcher id) -> the message of each dispatcher that refuses a scenario.

    A dispatcher refuses a scenario it cannot handle by raising when it is bound to the plant
    (a plugin that cannot drive zone control, say); building the plant binds it, so a
    refusal is known before any run. Other errors are left for the runs to record.
    """
    refused = {}
    for scenario in scenarios:
        testbed = getattr(scenario, "testbed", PLANT_TESTBED)
        for recipe in recipes:
            try:
                dispatcher: Any = recipe.build()
            except Exception:
                continue  # not a refusal: the runs record it as a failure
            # A dispatcher of another testbed (its ``testbed`` attribute) is not run here.
            wants = getattr(dispatcher, "testbed", PLANT_TESTBED)
            if wants != testbed:
                refused[(scenario.name, recipe.id)] = (
                    f"it runs on testbed {wants!r}, this scenario is of {testbed!r}"
                )
                continue
            if testbed != PLANT_TESTBED:
                continue
            try:
                Plant(scenario, load_layout(scenario.layout), dispatcher, seed=0)
            except (ControllerError, ValueError) as error:
                refused[(scenario.name, recipe.id)] = f"{type(error).__name__}: {error}"
            except Exception:
                continue
    return refused


def refused_rows(
    refused: dict[tuple[str, str], str],
    scenarios: Sequence[Scenario],
    families: dict[str, str],
) -> list[dict[str, Any]]:
    """One leaderboard row (status ``refused``) per refused scenario and dispatcher."""
    by_name = {scenario.name: scenario for scenario in scenarios}
    rows = []
    for (name, dispatcher), message in refused.items():
        score_name = by_name[name].metrics.score
        rows.append(
            {
                "scenario": name,
                "dispatcher": dispatcher,
                "family": families.get(dispatcher, "plugin"),
                "seed": "",
                "status": "refused",
                "score_name": score_name,
                "higher_is_better": HIGHER_IS_BETTER[score_name],
                "score": math.nan,
                "bound": math.nan,
                "error": message,
            }
        )
    return rows


def plan(
    scenarios: Sequence[Scenario],
    recipes: Sequence[DispatcherRecipe],
    families: dict[str, str],
    *,
    seeds: int,
    horizon_s: float,
    train_horizon_s: float,
    out: Path,
    context: RunContext,
    refused: dict[tuple[str, str], str] | None = None,
    debug: bool = False,
) -> SuitePlan:
    """The training runs of the learners among ``recipes`` (none where ``refused``);
    evaluation follows training."""
    learners = [r for r in recipes if is_learner(r)]
    train_seeds = list(range(1, seeds + 1))
    specs = []
    for scenario in scenarios:
        for recipe in learners:
            if (scenario.name, recipe.id) in (refused or {}):
                continue
            for seed in train_seeds:
                spec = RunSpec(
                    scenario=scenario,
                    dispatcher=recipe,
                    seed=seed,
                    horizon_s=train_horizon_s,
                    debug=debug,
                    context=context,
                )
                specs.append(replace(spec, save_policy=spec.directory(out) / TRAINED_POLICY))
    return SuitePlan(
        train=specs,
        families=families,
        learners=[r.id for r in learners],
        seeds=train_seeds,
        held_out=list(range(HELD_OUT_START, HELD_OUT_START + seeds)),
        horizon_s=horizon_s,
        train_horizon_s=train_horizon_s,
    )


def evaluation_specs(
    suite: SuitePlan,
    scenarios: Sequence[Scenario],
    recipes: Sequence[DispatcherRecipe],
    train_out: Path,
    *,
    context: RunContext,
    refused: dict[tuple[str, str], str] | None = None,
    debug: bool = False,
) -> list[RunSpec]:
    """Every dispatcher on the held-out seeds; each learner frozen with its paired policy.

    A learner with no trained policy on a scenario (its training failed, e.g. a scenario it
    refuses) is not run there; ``untrained_rows`` lists it on the leaderboard with the error.
    """
    specs = []
    for scenario in scenarios:
        for recipe in recipes:
            if (scenario.name, recipe.id) in (refused or {}):
                continue
            if recipe.id not in suite.learners:
                specs += [
                    RunSpec(
                        scenario=scenario,
                        dispatcher=recipe,
                        seed=seed,
                        horizon_s=suite.horizon_s,
                        debug=debug,
                        context=context,
                    )
                    for seed in suite.held_out
                ]
                continue
            trained = [
                TrainedRun(
                    directory=spec.directory(train_out),
                    scenario=scenario,
                    dispatcher=recipe.id,
                    kwargs=recipe.kwargs,
                    seed=spec.seed,
                    horizon_s=spec.horizon_s,
                    policy=spec.directory(train_out) / TRAINED_POLICY,
                )
                for spec in suite.train
                if spec.scenario.name == scenario.name
                and spec.recipe.id == recipe.id
                and (spec.directory(train_out) / TRAINED_POLICY).is_file()
            ]
            if not trained:
                continue
            pairs = pair_policies(trained, suite.held_out)
            for seed in suite.held_out:
                run = pairs[seed]
                specs.append(
                    RunSpec(
                        scenario=scenario,
                        dispatcher=recipe,
                        seed=seed,
                        horizon_s=suite.horizon_s,
                        debug=debug,
                        load_policy=run.policy,
                        evaluation=True,
                        context=context,
                    )
                )
    return specs


def leaderboard_rows(
    specs: Sequence[RunSpec], out: Path, families: dict[str, str]
) -> list[dict[str, Any]]:
    """One ``reports.leaderboard.LEADERBOARD_COLUMNS`` row per evaluation run of ``specs``.

    The bound is the summary's ``score_bound``: for throughput the whole fleet's ceiling (the
    same for every dispatcher whatever number of AGVs it drives), for flow time
    ``fms.metrics.flow_time_bound`` over the measured window.
    """
    rows = []
    for spec in specs:
        scenario = spec.scenario
        score_name = scenario.metrics.score
        row: dict[str, Any] = {
            "scenario": scenario.name,
            "dispatcher": spec.recipe.id,
            "family": families.get(spec.recipe.id, "plugin"),
            "seed": spec.seed,
            "status": "failed",
            "score_name": score_name,
            "higher_is_better": HIGHER_IS_BETTER[score_name],
            "score": math.nan,
            "bound": math.nan,
            "error": "no result",
        }
        found = row_of(spec.directory(out))
        summary = _summary(spec.directory(out))
        if (
            found is not None
            and found["status"] == "ok"
            and summary is not None
            and score_name == "throughput"
            and "throughput_mix_per_min" not in summary
        ):
            row["error"] = (
                "run written before the served-mix score (docs/model.md section 7.2); "
                "run it again into a new --out"
            )
        elif found is not None and found["status"] == "ok" and summary is not None:
            bound = summary.get("score_bound")
            if bound is None:  # a run written before summaries carried it
                bound = _score_bound(scenario, summary)
            row.update(
                status="ok",
                score=summary.get("score"),
                bound=math.nan if bound is None else bound,
                error="",
                served_share_by_type=_cell(summary.get("served_share_by_type")),
                underserved_types=_cell(summary.get("underserved_types")),
            )
        elif found is not None:
            row["error"] = found["error"]
        rows.append(
            normalise_json(row) | {"score": _nan(row["score"]), "bound": _nan(row["bound"])}
        )
    return rows


def untrained_rows(
    suite: SuitePlan, train_out: Path, evaluated: Sequence[RunSpec]
) -> list[dict[str, Any]]:
    """Failed leaderboard rows for each learner and scenario that has no trained policy."""
    done = {(spec.scenario.name, spec.recipe.id) for spec in evaluated}
    rows = []
    for spec in suite.train:
        key = (spec.scenario.name, spec.recipe.id)
        if key in done:
            continue
        found = row_of(spec.directory(train_out))
        why = found["error"] if found is not None and found["error"] else "no policy saved"
        score_name = spec.scenario.metrics.score
        rows.append(
            {
                "scenario": spec.scenario.name,
                "dispatcher": spec.recipe.id,
                "family": suite.families.get(spec.recipe.id, "plugin"),
                "seed": spec.seed,
                "status": "failed",
                "score_name": score_name,
                "higher_is_better": HIGHER_IS_BETTER[score_name],
                "score": math.nan,
                "bound": math.nan,
                "error": f"training failed: {why}",
            }
        )
    return rows


def _score_bound(scenario: Scenario, summary: dict[str, Any]) -> float:
    if scenario.metrics.score == "throughput":
        return float(summary["bound_mix_full_fleet_per_min"])
    if "flow_time_bound_s" in summary:
        return float(summary["flow_time_bound_s"])
    window = (float(summary["warmup_s"]), float(summary["horizon_s"]))
    return flow_time_bound(scenario, load_layout(scenario.layout), window=window)


def _cell(values: Any) -> str:
    """A per-type list of a summary as one space-separated CSV cell."""
    if not isinstance(values, list):
        return ""
    return " ".join(
        "nan" if x is None else (f"{x:.6g}" if isinstance(x, float) else str(x)) for x in values
    )


def _nan(value: Any) -> float:
    return math.nan if value is None else float(value)


def _summary(directory: Path) -> dict[str, Any] | None:
    try:
        data = json.loads((directory / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None
