"""One benchmark run: build the dispatcher, simulate, write the run's files.

:func:`execute` is what every executor runs, in process, in a pool worker or on a Dask
worker: a picklable :class:`RunSpec` and an output root go in, the run's ``results.csv`` row
comes out, and the run's files are written by whoever ran it. Everything it needs travels in
the spec (the dispatcher's entry point and kwargs, the command line for the provenance), so a
worker needs neither the parent's registry nor its ``sys.argv``.

A run that raises (a plugin dispatcher's exception, say) is recorded, not propagated: its
directory gets ``error.json`` (type, message, traceback) and its row status ``"failed"``.
"""

from __future__ import annotations

import os
import platform
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import testbeds
from dispatchers import Dispatcher, registered, resolve
from dispatchers.registry import DispatcherSpec
from fms.scenario import Scenario
from fms.trace import TRACE_FILE
from fms_bench.protocol import check_fit, trained_on
from fms_bench.workspace import (
    RESULT_COLUMNS,
    normalise_json,
    provenance,
    run_dir,
    to_csv,
    to_json,
    write_atomic,
)
from learners.policy import is_policy_file, stamp_policy
from testbeds.base import Controllers, Outcome, Testbed

ProgressCallback = Callable[[float], None]
"""Called with the simulated time reached, after every chunk of a run."""

POLICY_HOOKS = {
    "save": "save_policy",
    "load": "load_policy",
    "eval": "set_evaluation",
}
"""The optional dispatcher methods the runner calls, by the CLI option that asks for them."""


@dataclass(frozen=True)
class DispatcherRecipe:
    """How to build a dispatcher anywhere: its id, entry point and keyword arguments.

    Attributes:
        id: the registered, versioned id (``nsf-v0``).
        entry_point: ``"module:attribute"`` of its class or factory.
        defaults: the registry's default kwargs.
        kwargs: the user's kwargs (``--set`` and ``--config``), overriding the defaults.
        source: where it was registered from (``"fms-bench"`` or the plugin's distribution),
            for the message when its entry point cannot be loaded.
        family: ``"rule"``, ``"learner"`` or ``"plugin"`` (``summary.json``'s
            ``dispatcher_family``: the report compares every dispatcher with the best rule).
    """

    id: str
    entry_point: str
    defaults: Mapping[str, Any] = field(default_factory=dict)
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    source: str = "fms-bench"
    family: str = "rule"

    @classmethod
    def resolve(cls, name: str, kwargs: Mapping[str, Any] | None = None) -> DispatcherRecipe:
        """The recipe for a registered id or bare name, with the user's ``kwargs``."""
        spec = resolve(name)
        return cls(
            id=spec.id,
            entry_point=spec.entry_point,
            defaults=dict(spec.kwargs),
            kwargs=dict(kwargs or {}),
            source=spec.source,
            family=spec.family,
        )

    @property
    def name(self) -> str:
        """The id without its version."""
        return self.id.rsplit("-v", 1)[0]

    def factory(self) -> Callable[..., Dispatcher]:
        """Import the entry point (``UnknownDispatcherError`` if it cannot be loaded)."""
        return DispatcherSpec(id=self.id, entry_point=self.entry_point, source=self.source).load()

    def entry(self, testbed: Testbed) -> tuple[Callable[..., Any], dict[str, Any]]:
        """The class or factory that builds this dispatcher's controller on ``testbed``, and
        the kwargs that replace the registry's defaults there: what the testbed's declaration
        says (``testbeds.base.Controllers``), the declaration checked against the registry.

        Raises:
            TestbedError: the dispatcher does not run there, a setting changes what its id
                means there, or the testbed declares an id the registry does not know.
        """
        controllers = _checked(testbed)
        return controllers.entry(self.id, tuple(self.kwargs), registered_entry=self.factory)

    def build(self, scenario: Any = None) -> Dispatcher:
        """A new dispatcher, as ``dispatchers.make(id, **kwargs)`` would build it; for a
        scenario, the controller its testbed declares for this id (on the plant the
        registered entry point itself, ``testbeds.base.Controllers``)."""
        if scenario is None:
            return self.factory()(**{**self.defaults, **self.kwargs})
        controllers = _checked(testbeds.of(scenario))
        built: Dispatcher = controllers.build(
            self.id, self.kwargs, defaults=self.defaults, registered_entry=self.factory
        )
        return built


def _checked(testbed: Testbed) -> Controllers:
    """The testbed's declared controllers, every declared id checked against the registry."""
    controllers = testbed.controllers
    if controllers.declared:
        controllers.check({spec.id for spec in registered()})
    return controllers


@dataclass(frozen=True)
class RunContext:
    """What the sweep that a run belongs to was: for the run's provenance.

    Attributes:
        command_line: the command that started the sweep.
        executor: ``"in-process"``, ``"local"`` or ``"dask"``.
        workers: worker processes of the executor.
        scheduler: the Dask scheduler's address, if an existing cluster ran it.
        git_commit: the source tree's commit, looked up once by the parent.
    """

    command_line: tuple[str, ...] = ()
    executor: str = "in-process"
    workers: int = 1
    scheduler: str | None = None
    git_commit: str | None = None


@dataclass(frozen=True)
class RunSpec:
    """What to run: one scenario, one dispatcher, one seed, one horizon.

    Attributes:
        scenario: the resolved scenario, of any testbed (``testbeds``).
        dispatcher: a registered dispatcher id or bare name, or a recipe; a name is resolved
            to its recipe on construction, so the spec can be run where the registry differs.
        seed: the run's seed.
        horizon_s: the horizon in its testbed's unit: simulated seconds for the plant,
            steps for the taxi (``Testbed.horizon_unit``).
        debug: check the plant's invariants after every event.
        load_policy: a file to pass to the dispatcher's ``load_policy`` before the run.
        save_policy: a file to pass to the dispatcher's ``save_policy`` after the run.
        evaluation: call the dispatcher's ``set_evaluation(True)`` before the run.
        allow_other_scenario: a loaded policy may come from another scenario (a transfer
            study; the run is marked ``"transfer": true``); see ``fms_bench.protocol``.
        trace: record the run's trace into the run directory's ``trace.npz`` (``fms.trace``,
            the plant's testbed only: see :func:`check_traceable`); the results are those of
            an untraced run.
        context: the sweep's provenance.
    """

    scenario: Scenario | Any
    dispatcher: DispatcherRecipe | str
    seed: int
    horizon_s: float
    debug: bool = False
    load_policy: Path | None = None
    save_policy: Path | None = None
    evaluation: bool = False
    allow_other_scenario: bool = False
    trace: bool = False
    context: RunContext = field(default_factory=RunContext)

    def __post_init__(self) -> None:
        if isinstance(self.dispatcher, str):
            object.__setattr__(self, "dispatcher", DispatcherRecipe.resolve(self.dispatcher))

    @property
    def recipe(self) -> DispatcherRecipe:
        """The dispatcher's recipe."""
        assert isinstance(self.dispatcher, DispatcherRecipe)
        return self.dispatcher

    @property
    def name(self) -> str:
        """``<scenario>-<dispatcher>-seed<seed>``: the run's name in file names and messages."""
        return f"{self.scenario.name}-{self.recipe.id}-seed{self.seed}"

    def directory(self, out_root: Path) -> Path:
        """The run's directory under ``out_root``."""
        return run_dir(out_root, self.scenario.name, self.recipe.id, self.seed)

    def identity(self) -> dict[str, Any]:
        """The settings that decide a run's results, as recorded in its ``summary.json``."""
        return {
            "dispatcher": self.recipe.id,
            "seed": self.seed,
            "horizon_s": self.horizon_s,
            "dispatcher_kwargs": normalise_json(dict(self.recipe.kwargs)),
            "load_policy": str(self.load_policy) if self.load_policy is not None else None,
            "evaluation": self.evaluation,
        }


def traceable(scenario: Any) -> bool:
    """Whether runs of ``scenario``'s testbed can be traced (its optional ``traces`` flag)."""
    return bool(getattr(testbeds.of(scenario), "traces", False))


def check_traceable(scenario: Any) -> None:
    """``TestbedError`` (one line) if ``scenario``'s testbed cannot trace its runs."""
    if not traceable(scenario):
        name = testbeds.of(scenario).name
        raise testbeds.TestbedError(
            f"scenario {scenario.name!r} (testbed {name!r}) cannot be traced: --trace "
            "records the plant's AGVs and buffers (testbed 'plant' only)"
        )


def simulate_in_chunks(
    spec: RunSpec,
    dispatcher: Dispatcher,
    progress: ProgressCallback | None = None,
    *,
    trace_path: Path | None = None,
) -> Outcome:
    """Simulate ``spec`` with ``dispatcher`` on its scenario's testbed (``testbeds``).

    The testbed cuts the horizon into chunks for ``progress`` without changing a single
    event or random draw (the tests check the plant's runs are bit-identical to
    ``fms.run.simulate``'s).

    With ``trace_path``, the run is traced (``fms.trace``) and its trace written there
    (atomically) before the summary is made.

    Returns:
        The testbed's outcome: summary, time-series columns and rows.
    """
    testbed = testbeds.of(spec.scenario)
    # Only a traced run passes trace_path: a testbed without tracing keeps its signature.
    extra: dict[str, Any] = {}
    if trace_path is not None:
        check_traceable(spec.scenario)
        extra["trace_path"] = trace_path
    return testbed.simulate(
        spec.scenario,
        dispatcher,
        seed=spec.seed,
        horizon=spec.horizon_s,
        debug=spec.debug,
        progress=progress,
        **extra,
    )


def error_row(spec: RunSpec, message: str) -> dict[str, Any]:
    """The ``results.csv`` row of a run that failed with ``message``."""
    row: dict[str, Any] = dict.fromkeys(RESULT_COLUMNS)
    row.update(
        scenario=spec.scenario.name,
        dispatcher=spec.recipe.id,
        seed=spec.seed,
        status="failed",
        horizon_s=spec.horizon_s,
        error=message,
    )
    return row


def record_failure(
    spec: RunSpec, out_root: Path, *, kind: str, message: str, trace: str, wall_s: float | None
) -> dict[str, Any]:
    """Write the run's ``error.json`` and return its failed row.

    Workers call it for a run that raised; the parent calls it for a run whose worker died.
    """
    directory = spec.directory(out_root)
    write_atomic(
        directory / "error.json",
        to_json(
            {
                **spec.identity(),
                "scenario": spec.scenario.name,
                "type": kind,
                "message": message,
                "traceback": trace,
                "wall_s": wall_s,
            }
        ),
    )
    return error_row(spec, f"{kind}: {message}")


def _save_policy(dispatcher: Any, path: Path, record: Mapping[str, Any] | None) -> None:
    """Save through a temporary name with the same suffix, then rename: never half a file.

    A learners' ``.npz`` policy gets ``record`` (what it was trained on) in its metadata; a
    plugin's own file format is left as the plugin wrote it.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        dispatcher.save_policy(tmp)
        if record and is_policy_file(tmp):
            stamp_policy(tmp, dict(record))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def execute(
    spec: RunSpec, out_root: Path, progress: ProgressCallback | None = None
) -> dict[str, Any]:
    """Run ``spec`` and write its files under ``out_root``; return its ``results.csv`` row.

    Files are written atomically and ``summary.json`` last, so a run directory with a
    ``summary.json`` is complete. A run that raises writes ``error.json`` instead and returns
    a row with status ``"failed"``; only ``KeyboardInterrupt`` and ``SystemExit`` propagate.

    Args:
        spec: what to run.
        out_root: the sweep's output directory.
        progress: called with the simulated time reached, a few dozen times per run.
    """
    recipe = spec.recipe
    directory = spec.directory(out_root)
    directory.mkdir(parents=True, exist_ok=True)
    # A directory holds one outcome: the previous one goes before the run starts.
    for stale in ("summary.json", "error.json", TRACE_FILE):
        (directory / stale).unlink(missing_ok=True)
    started = datetime.now(UTC).isoformat(timespec="seconds")
    clock = time.perf_counter()
    context = spec.context

    def write_provenance(wall_s: float) -> None:
        record = provenance(
            wall_s=wall_s,
            started_utc=started,
            command_line=list(context.command_line),
            commit=context.git_commit,
        )
        record["executor"] = {
            "kind": context.executor,
            "workers": context.workers,
            "scheduler": context.scheduler,
            "host": platform.node(),
            "pid": os.getpid(),
        }
        write_atomic(directory / "provenance.json", to_json(record))

    write_atomic(
        directory / "scenario.toml", testbeds.of(spec.scenario).scenario_to_toml(spec.scenario)
    )
    loaded: Mapping[str, Any] = {}
    transfer = False
    try:
        dispatcher: Any = recipe.build(spec.scenario)
        if spec.load_policy is not None:
            fit = check_fit(
                spec.load_policy,
                dispatcher=recipe.id,
                scenario=spec.scenario,
                allow_other_scenario=spec.allow_other_scenario,
            )
            loaded, transfer = fit.record, fit.transfer
            dispatcher.load_policy(spec.load_policy)
        train_offline = getattr(dispatcher, "train_offline", None)
        if spec.save_policy is not None and not spec.evaluation and callable(train_offline):
            # A learner trained outside the run (the deep-RL baselines, on FleetDispatch-v0):
            # it trains first, then the run scores what it learned on the training seed.
            train_offline(
                scenario=spec.scenario,
                seed=spec.seed,
                horizon_s=spec.horizon_s,
                directory=directory,
            )
        if spec.evaluation:
            dispatcher.set_evaluation(True)
        trace_path = directory / TRACE_FILE if spec.trace else None
        outcome = simulate_in_chunks(spec, dispatcher, progress, trace_path=trace_path)
        end_training = getattr(dispatcher, "end_training", None)
        if spec.save_policy is not None and not spec.evaluation and callable(end_training):
            # A learner's last word on its tables before they are saved (its stats say
            # what it did): the AGV learners plan on what they saw (learners.maxq).
            end_training()
        stats = dispatcher.stats() if callable(getattr(dispatcher, "stats", None)) else None
    except Exception as error:
        wall_s = time.perf_counter() - clock
        write_provenance(wall_s)
        return record_failure(
            spec,
            out_root,
            kind=type(error).__name__,
            message=str(error),
            trace=traceback.format_exc(),
            wall_s=wall_s,
        )
    wall_s = time.perf_counter() - clock
    summary: dict[str, Any] = {
        "dispatcher": recipe.id,
        "dispatcher_family": recipe.family,
        **outcome.summary,
    }
    summary.update({key: value for key, value in spec.identity().items() if key not in summary})
    summary["transfer"] = transfer
    if spec.load_policy is not None:
        summary["policy_trained_on"] = dict(loaded)
    summary["trace"] = spec.trace  # whether trace.npz is beside it; no result depends on it
    if stats is not None:
        summary["dispatcher_stats"] = dict(stats)
    summary["wall_s"] = wall_s
    summary["wall_actions_per_s"] = summary["primitive_actions"] / wall_s if wall_s > 0 else None
    write_atomic(directory / "timeseries.csv", to_csv(outcome.columns, outcome.rows))
    write_provenance(wall_s)
    if spec.save_policy is not None:
        # A policy that cannot be saved must not cost the run: its files are written all
        # the same, and summary.json says why the policy is missing.
        if spec.evaluation and loaded:
            record: Mapping[str, Any] = loaded  # a frozen policy: trained on what it was
        else:
            record = trained_on(
                dispatcher=recipe.id,
                settings={**recipe.defaults, **recipe.kwargs},
                scenario=spec.scenario,
                seed=spec.seed,
                horizon_s=spec.horizon_s,
                before=loaded if spec.load_policy is not None else None,
            )
        try:
            _save_policy(dispatcher, spec.save_policy, record)
        except Exception as error:
            summary["policy_save_error"] = f"{type(error).__name__}: {error}"
        else:
            summary["saved_policy"] = str(spec.save_policy)
    write_atomic(directory / "summary.json", to_json(summary))
    return row_from_summary(summary)


def row_from_summary(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The ``results.csv`` row of a complete run, from its summary."""
    row = {column: summary.get(column) for column in RESULT_COLUMNS}
    for column in ("served_share_by_type", "underserved_types"):
        # Per part type: one cell, space-separated (the plant's types; other testbeds have none).
        values = row[column]
        if isinstance(values, list):
            row[column] = " ".join(
                "nan" if x is None else (f"{x:.6g}" if isinstance(x, float) else str(x))
                for x in values
            )
    row["status"] = "ok"
    save_error = summary.get("policy_save_error")
    row["error"] = f"policy not saved: {save_error}" if save_error else ""
    return row


def row_from_error(error: Mapping[str, Any]) -> dict[str, Any]:
    """The ``results.csv`` row of a failed run, from its ``error.json``."""
    row: dict[str, Any] = dict.fromkeys(RESULT_COLUMNS)
    for key in ("scenario", "dispatcher", "seed", "horizon_s", "wall_s"):
        row[key] = error.get(key)
    row["status"] = "failed"
    row["error"] = f"{error.get('type', 'Error')}: {error.get('message', '')}"
    return row
