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

import functools
import os
import platform
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from dispatchers import Dispatcher, resolve
from dispatchers.registry import DispatcherSpec
from fms.layout import Layout, load_layout
from fms.metrics import TIMESERIES_COLUMNS, TimeseriesRecorder, summarize
from fms.plant import Plant
from fms.scenario import Scenario, scenario_to_toml
from fms.trace import TRACE_FILE, Trace, TraceRecorder, save_trace
from fms_bench.workspace import (
    RESULT_COLUMNS,
    normalise_json,
    provenance,
    run_dir,
    to_csv,
    to_json,
    write_atomic,
)

ProgressCallback = Callable[[float], None]
"""Called with the simulated time reached, after every chunk of a run."""

PROGRESS_CHUNKS = 50
"""A run with a progress callback is simulated in this many chunks of simulated time."""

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
    """

    id: str
    entry_point: str
    defaults: Mapping[str, Any] = field(default_factory=dict)
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def resolve(cls, name: str, kwargs: Mapping[str, Any] | None = None) -> DispatcherRecipe:
        """The recipe for a registered id or bare name, with the user's ``kwargs``."""
        spec = resolve(name)
        return cls(
            id=spec.id,
            entry_point=spec.entry_point,
            defaults=dict(spec.kwargs),
            kwargs=dict(kwargs or {}),
        )

    @property
    def name(self) -> str:
        """The id without its version."""
        return self.id.rsplit("-v", 1)[0]

    def factory(self) -> Callable[..., Dispatcher]:
        """Import the entry point (``UnknownDispatcherError`` if it cannot be loaded)."""
        return DispatcherSpec(id=self.id, entry_point=self.entry_point).load()

    def build(self) -> Dispatcher:
        """A new dispatcher, as ``dispatchers.make(id, **kwargs)`` would build it."""
        return self.factory()(**{**self.defaults, **self.kwargs})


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
        scenario: the resolved scenario.
        dispatcher: a registered dispatcher id or bare name, or a recipe; a name is resolved
            to its recipe on construction, so the spec can be run where the registry differs.
        seed: the run's seed.
        horizon_s: simulated seconds.
        debug: check the plant's invariants after every event.
        load_policy: a file to pass to the dispatcher's ``load_policy`` before the run.
        save_policy: a file to pass to the dispatcher's ``save_policy`` after the run.
        evaluation: call the dispatcher's ``set_evaluation(True)`` before the run.
        trace: record the run's trace (``fms.trace``) into the run directory's
            ``trace.npz``; the results are those of an untraced run.
        context: the sweep's provenance.
    """

    scenario: Scenario
    dispatcher: DispatcherRecipe | str
    seed: int
    horizon_s: float
    debug: bool = False
    load_policy: Path | None = None
    save_policy: Path | None = None
    evaluation: bool = False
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


@functools.lru_cache(maxsize=16)
def _layout(source: str) -> Layout:
    """Layouts are immutable: load each once per process, not once per run."""
    return load_layout(source)


def _save_trace(trace: Trace, path: Path) -> None:
    """Write the trace under a temporary name, then rename: a reader never sees half a file."""
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        save_trace(trace, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def simulate_in_chunks(
    spec: RunSpec,
    dispatcher: Dispatcher,
    progress: ProgressCallback | None = None,
    *,
    trace_path: Path | None = None,
) -> tuple[dict[str, object], list[tuple[float, ...]]]:
    """Run the plant as ``fms.run.simulate`` does, in chunks of simulated time.

    ``Plant.run(until=t)`` may be called repeatedly; the events and random draws are the
    same however the horizon is cut, so the results are bit-identical to ``simulate``'s
    (the tests check it). With ``progress``, the horizon is cut into ``PROGRESS_CHUNKS``
    chunks and ``progress(t)`` is called after each.

    With ``trace_path``, the run is traced (``fms.trace``) and its trace written there
    (atomically) before the summary is made.

    Returns:
        The summary (``fms.metrics.summarize``) and the time-series rows.
    """
    scenario = spec.scenario
    horizon = spec.horizon_s
    if not horizon > 0:
        raise ValueError(f"horizon must be a positive number of seconds (got {horizon})")
    plant = Plant(scenario, _layout(scenario.layout), dispatcher, seed=spec.seed, debug=spec.debug)
    recorder = TimeseriesRecorder(plant, scenario.metrics.window_s)
    plant.env.process(recorder.process())
    tracer = TraceRecorder(plant) if trace_path is not None else None
    observer = tracer.observe if tracer is not None else None
    if progress is None:
        plant.run(until=horizon, observer=observer)
    else:
        for k in range(1, PROGRESS_CHUNKS + 1):
            until = horizon if k == PROGRESS_CHUNKS else horizon * k / PROGRESS_CHUNKS
            plant.run(until=until, observer=observer)
            progress(until)
    plant.check_invariants()
    recorder.sample()
    if tracer is not None and trace_path is not None:
        _save_trace(tracer.trace(horizon), trace_path)
    return summarize(plant, horizon_s=horizon), recorder.rows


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


def _save_policy(dispatcher: Any, path: Path) -> None:
    """Save through a temporary name with the same suffix, then rename: never half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        dispatcher.save_policy(tmp)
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

    write_atomic(directory / "scenario.toml", scenario_to_toml(spec.scenario))
    try:
        dispatcher: Any = recipe.build()
        if spec.load_policy is not None:
            dispatcher.load_policy(spec.load_policy)
        if spec.evaluation:
            dispatcher.set_evaluation(True)
        trace_path = directory / TRACE_FILE if spec.trace else None
        summary_part, timeseries = simulate_in_chunks(
            spec, dispatcher, progress, trace_path=trace_path
        )
        stats = dispatcher.stats() if callable(getattr(dispatcher, "stats", None)) else None
        if spec.save_policy is not None:
            _save_policy(dispatcher, spec.save_policy)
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
    summary: dict[str, Any] = {"dispatcher": recipe.id, **summary_part}
    summary.update({key: value for key, value in spec.identity().items() if key not in summary})
    summary["trace"] = spec.trace  # whether trace.npz is beside it; no result depends on it
    if spec.save_policy is not None:
        summary["saved_policy"] = str(spec.save_policy)
    if stats is not None:
        summary["dispatcher_stats"] = dict(stats)
    summary["wall_s"] = wall_s
    summary["wall_actions_per_s"] = summary["primitive_actions"] / wall_s if wall_s > 0 else None
    write_atomic(directory / "timeseries.csv", to_csv(TIMESERIES_COLUMNS, timeseries))
    write_provenance(wall_s)
    write_atomic(directory / "summary.json", to_json(summary))
    return row_from_summary(summary)


def row_from_summary(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The ``results.csv`` row of a complete run, from its summary."""
    row = {column: summary.get(column) for column in RESULT_COLUMNS}
    row["status"] = "ok"
    row["error"] = ""
    return row


def row_from_error(error: Mapping[str, Any]) -> dict[str, Any]:
    """The ``results.csv`` row of a failed run, from its ``error.json``."""
    row: dict[str, Any] = dict.fromkeys(RESULT_COLUMNS)
    for key in ("scenario", "dispatcher", "seed", "horizon_s", "wall_s"):
        row[key] = error.get(key)
    row["status"] = "failed"
    row["error"] = f"{error.get('type', 'Error')}: {error.get('message', '')}"
    return row
