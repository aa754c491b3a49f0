"""``fms-bench reproduce``: every experiment of the paper, run through the sweep machinery.

The experiments are data (:mod:`fms_bench.experiments`). For each one this module resolves the
runs it needs into run specs, decides whether it can run here (an experiment on a testbed this
installation lacks, one not in ``testbeds.TESTBEDS``, is "not yet runnable", with the reason),
computes the counts the paper states from the learners' own abstractions, and runs every spec
with the executors of ``fms-bench run`` (local pool or Dask, resumable). The runs of one
horizon and one settings variant share a folder, ``DIR/runs/<variant>-<horizon>s/``, laid out
like any sweep, so experiments asking for the same run share it. ``DIR/reproduction.json``
records the plan; the report (``reports.reproduction``) reads only that file and the run
files.

Learned policies are run online, learning from the first second, as the paper's Figures 3 and
6-16 plot them (throughput during learning against time); no claim of the paper is about a
frozen policy, so none goes through ``fms-bench evaluate``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import testbeds
from dispatchers import UnknownDispatcherError
from fms.layout import LayoutError, load_layout
from fms.plant import Plant
from fms.scenario import Scenario, ScenarioError
from fms_bench.experiments import Experiment, ExperimentError
from fms_bench.runner import DispatcherRecipe, RunContext, RunSpec
from fms_bench.settings import SettingsError, validate

PLAN_FILE = "reproduction.json"
"""The plan of a reproduction, written into its output folder before any run."""


def root_name(variant: str, horizon_s: float) -> str:
    """The folder under ``DIR/runs/`` of the runs of one settings variant and horizon."""
    return f"{variant or 'default'}-{horizon_s:g}s"


@dataclass
class Planned:
    """One experiment as it will run here.

    Attributes:
        experiment: its definition.
        runnable: whether this installation has its testbed, scenarios and dispatchers.
        reason: why not, if not.
        runs: one entry per (group, dispatcher): label, scenario, dispatcher id, kwargs,
            run folder (relative to ``DIR``) and seeds.
        specs: (run folder, spec) for every run it needs.
        counts: for a count experiment, each count's name, the paper's value and ours.
    """

    experiment: Experiment
    runnable: bool = True
    reason: str = ""
    runs: list[dict[str, Any]] = field(default_factory=list)
    specs: list[tuple[str, RunSpec]] = field(default_factory=list)
    counts: list[dict[str, Any]] = field(default_factory=list)


def _agv_counts(scenario: Scenario) -> dict[str, int]:
    """The counts of docs/model.md section 9, from ``learners.agv``'s own key sizes."""
    from learners.agv import build_graph

    class _Idle:
        level = "primitive"

        def bind(self, plant: Plant, rng: np.random.Generator) -> None:
            pass

        def decide(self, agv: int) -> int:
            return 4

    plant = Plant(scenario, load_layout(scenario.layout), _Idle(), seed=1)  # type: ignore[arg-type]
    n = plant.n_types
    graph = build_graph(plant, cooperative_root=False, cooperative_nav=False)
    tasks = graph.graph.subtasks
    nav = next(iter(graph.nav.values()))
    levels = (plant.input_capacity + 1) ** n * (plant.output_capacity + 1) ** n
    return {
        "flat state space": len(plant.layout.node_ids) * levels * (2 * n + 1) * 2**n,
        "navigation subtask values": tasks[nav].key_size,
        "DMi states": tasks[graph.graph.index("DM1")].key_size,
        "DAi states": tasks[graph.graph.index("DA1")].key_size,
    }


COUNTERS: dict[str, Callable[[Any], dict[str, int]]] = {"plant": _agv_counts}
"""Experiment testbed -> the function that gives its counts by name (for ``[[counts]]``
experiments), for a testbed whose plug has no ``counts``: the plant, whose learners live in
``learners/`` (which its plug may not import). Every other testbed's counts are its plug's
``counts(scenario)`` (``testbeds.taxi.graph.counts``, ``testbeds.trash.graph.counts``)."""

COUNT_SCENARIOS = {"plant": "paper", "taxi": "taxi-rate10", "trash": "trash"}
"""Testbed -> the scenario its counts are computed on."""


def installed(testbed: str) -> bool:
    """Whether this installation has the testbed an experiment names."""
    return testbed in testbeds.TESTBEDS


def _scenario(name: str, cache: dict[str, Any]) -> Any:
    if name not in cache:
        cache[name] = testbeds.load_scenario(name)
    return cache[name]


def plan(
    experiments: Sequence[Experiment],
    *,
    quick: bool,
    seeds: int | None = None,
    context: RunContext | None = None,
) -> list[Planned]:
    """Resolve each experiment into its runs (or the reason it cannot run here).

    Raises:
        ExperimentError: an experiment on an installed testbed whose scenario, dispatcher or
            setting it refuses (a definition error, never "not yet runnable"), or two
            experiments needing one run folder with different kwargs.
    """
    context = context or RunContext()
    scenarios: dict[str, Any] = {}
    planned = []
    owners: dict[tuple[str, str, str], tuple[str, dict[str, Any]]] = {}
    for experiment in experiments:
        entry = Planned(experiment)
        planned.append(entry)
        horizon = experiment.horizon(quick=quick)
        n_seeds = experiment.n_seeds(quick=quick, override=seeds)
        if not installed(experiment.testbed):
            entry.runnable = False
            entry.reason = (
                f"the {experiment.testbed} testbed is not here yet: this installation has "
                f"{', '.join(sorted(_installed_names()))}"
            )
            continue
        try:
            if experiment.counts:
                entry.counts = _counts(experiment, scenarios)
            for group in experiment.runs:
                scenario = _scenario(group.scenario, scenarios)
                root = f"runs/{root_name(group.variant, horizon)}"
                for dispatcher in group.dispatchers:
                    recipe = DispatcherRecipe.resolve(dispatcher, group.settings)
                    validate(recipe, scenarios=[scenario])
                    entry.runs.append(
                        {
                            "label": group.label(dispatcher),
                            "scenario": scenario.name,
                            "dispatcher": recipe.id,
                            "kwargs": dict(group.settings),
                            "root": root,
                            "seeds": list(range(1, n_seeds + 1)),
                            "horizon_s": horizon,
                            "horizon_unit": testbeds.of(scenario).horizon_unit,
                        }
                    )
                    key = (root, scenario.name, recipe.id)
                    kwargs = dict(recipe.kwargs)
                    if key in owners and owners[key][1] != kwargs:
                        raise ExperimentError(
                            f"experiments {owners[key][0]} and {experiment.name} both run "
                            f"{recipe.id} on {scenario.name} in {root} with other settings; "
                            "give one of them a 'variant'"
                        )
                    owners[key] = (experiment.name, kwargs)
                    for seed in range(1, n_seeds + 1):
                        spec = RunSpec(
                            scenario=scenario,
                            dispatcher=recipe,
                            seed=seed,
                            horizon_s=horizon,
                            context=context,
                        )
                        entry.specs.append((root, spec))
        except (ScenarioError, LayoutError, UnknownDispatcherError, SettingsError) as error:
            # The testbed is here: a scenario or dispatcher it refuses is a definition error.
            raise ExperimentError(f"experiment {experiment.name}: {error}") from error
        except _NoCounter as error:
            entry.runnable = False
            entry.reason = str(error)
    return planned


def _installed_names() -> list[str]:
    return list(testbeds.TESTBEDS)


class _NoCounter(Exception):
    pass


def _counter(testbed: str) -> Callable[[Any], dict[str, int]] | None:
    if testbed in COUNTERS:
        return COUNTERS[testbed]
    counts: Callable[[Any], dict[str, int]] | None = getattr(testbeds.get(testbed), "counts", None)
    return counts


def _counts(experiment: Experiment, scenarios: dict[str, Any]) -> list[dict[str, Any]]:
    counter = _counter(experiment.testbed)
    if counter is None:
        raise _NoCounter(
            f"no counts for the {experiment.testbed} testbed (its testbed has no counts(), "
            f"nor has fms_bench.reproduce.COUNTERS: {', '.join(sorted(COUNTERS))})"
        )
    ours = counter(_scenario(COUNT_SCENARIOS[experiment.testbed], scenarios))
    rows = []
    for count in experiment.counts:
        if count.name not in ours:
            raise ExperimentError(
                f"experiment {experiment.name}: no count named {count.name!r}; the "
                f"{experiment.testbed} counts are: {', '.join(ours)}"
            )
        rows.append(
            {
                "name": count.name,
                "paper": count.paper,
                "paper_text": count.paper_text,
                "ours": ours[count.name],
                "scenario": COUNT_SCENARIOS[experiment.testbed],
            }
        )
    return rows


def unique_specs(planned: Sequence[Planned]) -> dict[str, list[RunSpec]]:
    """Run folder -> the specs to run there, each once, in plan order."""
    by_root: dict[str, dict[tuple[str, str, int], RunSpec]] = {}
    for entry in planned:
        for root, spec in entry.specs:
            key = (spec.scenario.name, spec.recipe.id, spec.seed)
            by_root.setdefault(root, {}).setdefault(key, spec)
    return {root: list(specs.values()) for root, specs in by_root.items()}


def with_context(planned: Sequence[Planned], context: RunContext) -> None:
    """Give every spec the sweep's provenance (the executor is known only once made)."""
    for entry in planned:
        entry.specs = [(r, dataclasses.replace(s, context=context)) for r, s in entry.specs]


def without_out(command: Sequence[str]) -> list[str]:
    """``command`` with the value of ``--out`` written ``DIR``: the plan and the report are in
    that folder, and they carry no path of the machine that made them."""
    shown = []
    hide = False
    for arg in command:
        if hide:
            shown.append("DIR")
            hide = False
        elif arg == "--out":
            shown.append(arg)
            hide = True
        elif arg.startswith("--out="):
            shown.append("--out=DIR")
        else:
            shown.append(arg)
    return shown


def plan_record(
    planned: Sequence[Planned], *, quick: bool, command: Sequence[str]
) -> dict[str, Any]:
    """What ``DIR/reproduction.json`` holds: the definitions and how they were run."""
    experiments = []
    for entry in planned:
        definition = dataclasses.asdict(entry.experiment)
        experiments.append(
            {
                "definition": definition,
                "runnable": entry.runnable,
                "reason": entry.reason,
                "runs": entry.runs,
                "counts": [
                    {**row, "ratio": row["ours"] / row["paper"] if row["paper"] else math.nan}
                    for row in entry.counts
                ],
                "horizon_s": entry.experiment.horizon(quick=quick),
            }
        )
    return {"quick": quick, "command": without_out(command), "experiments": experiments}


@dataclass
class Reproduction:
    """What :func:`reproduce` did: the plan, the runs that failed, whether it was stopped."""

    planned: list[Planned]
    failed: list[tuple[str, str]] = field(default_factory=list)
    interrupted: bool = False
    ran: int = 0
    skipped: int = 0


def holds_reproduction(out: Path) -> bool:
    """Whether ``out`` already holds a reproduction (its plan or any run)."""
    from fms_bench.sweep import holds_results

    runs = out / "runs"
    return (out / PLAN_FILE).exists() or (
        runs.is_dir() and any(holds_results(root) for root in runs.iterdir() if root.is_dir())
    )


def refuse_changed_runs(by_root: dict[str, list[RunSpec]], out: Path) -> None:
    """``--resume`` completes a reproduction; it never replaces a finished run of other
    settings (``by_root``: :func:`unique_specs`).

    Raises:
        ExperimentError: naming the first such run and what differs.
    """
    from fms_bench.sweep import differs

    for root, specs in by_root.items():
        for spec in specs:
            why = differs(spec, out / root)
            if why is not None:
                raise ExperimentError(
                    f"--resume: {root}/{spec.scenario.name}/{spec.recipe.id}/seed-"
                    f"{spec.seed} holds another run ({why}); choose another --out"
                )


def reproduce(
    planned: list[Planned],
    out: Path,
    *,
    quick: bool,
    executor_kind: str,
    workers: int,
    scheduler: str | None,
    resume: bool,
    bar: bool,
    quiet: bool,
    command: Sequence[str],
) -> Reproduction:
    """Write the plan, then run every needed spec, one sweep per run folder.

    Raises:
        ExperimentError: with ``resume``, a finished run of other settings in a run folder
            (nothing is replaced).
    """
    from fms_bench.executors import make_executor
    from fms_bench.sweep import is_complete, run_sweeps
    from fms_bench.workspace import to_json, write_atomic

    by_root = unique_specs(planned)
    if resume:
        refuse_changed_runs(by_root, out)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / PLAN_FILE, to_json(plan_record(planned, quick=quick, command=command)))
    result = Reproduction(planned)
    todo = sum(
        1
        for root, specs in by_root.items()
        for spec in specs
        if not (resume and is_complete(spec, out / root))
    )
    # One executor for every run folder, the costliest runs first: a sweep per folder in
    # turn left cores idle while each folder's last runs finished.
    executor = make_executor(
        executor_kind, workers=workers, n_jobs=max(1, todo), scheduler=scheduler
    )
    sweeps = []
    for root, specs in by_root.items():
        context = dataclasses.replace(
            specs[0].context, executor=executor.kind, workers=executor.workers
        )
        sweeps.append(([dataclasses.replace(s, context=context) for s in specs], out / root))
    swept = run_sweeps(sweeps, executor, resume=resume, bar=bar, quiet=quiet, longest_first=True)
    for one in swept:
        result.skipped += len(one.skipped)
        result.ran += len(one.ran)
        result.failed += one.failed
        result.interrupted = result.interrupted or one.interrupted
    return result
