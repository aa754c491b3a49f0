"""A sweep: many runs into one output directory, resumable, with a progress bar.

The output directory is the sweep's state: each run's directory holds either a complete
run (``summary.json``, written last) or a failure (``error.json``), and ``results.csv`` is
rebuilt from the run directories after every sweep, so it is never ahead of or behind them.
``--resume`` skips the runs whose summary matches their spec and reruns the others.
"""

from __future__ import annotations

import json
import sys
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import testbeds
from fms.trace import TRACE_FILE
from fms_bench.executors import Executor, Job
from fms_bench.runner import RunSpec, row_from_error, row_from_summary
from fms_bench.workspace import RESULT_COLUMNS, normalise_json, to_csv, write_atomic

RESULTS = "results.csv"
_RUN_GLOB = "*/*/seed-*"


def _headline(row: Mapping[str, Any]) -> str:
    """The run's headline measure for a progress line, whatever its testbed."""
    if row.get("throughput_per_min") is not None:
        return f"{row['throughput_per_min']:.3f}/min"
    return f"{row.get('headline')} {row.get('headline_value'):.3f}"


def run_directories(out: Path) -> list[Path]:
    """Every run directory under ``out`` (``<scenario>/<dispatcher>/seed-<n>``), sorted."""
    return sorted(path for path in out.glob(_RUN_GLOB) if path.is_dir())


def holds_results(out: Path) -> bool:
    """Whether ``out`` already holds a sweep's results (a results.csv or any run outcome)."""
    if (out / RESULTS).exists():
        return True
    return any(
        (path / "summary.json").exists() or (path / "error.json").exists()
        for path in run_directories(out)
    )


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


_IDENTITY_DEFAULTS: dict[str, Any] = {
    "dispatcher_kwargs": {},
    "load_policy": None,
    "evaluation": False,
}


def differs(spec: RunSpec, out: Path) -> str | None:
    """Why the finished run in ``spec``'s directory is not a run of ``spec``; None if it is.

    None too when the directory holds no finished run (no ``summary.json``): nothing would be
    replaced. Otherwise the first setting that differs, e.g. ``horizon_s is 2000.0 there,
    3000.0 now``, or that the resolved scenario differs.
    """
    directory = spec.directory(out)
    summary = _read_json(directory / "summary.json")
    if summary is None:
        return None
    for key, wanted in spec.identity().items():
        found = summary.get(key, _IDENTITY_DEFAULTS.get(key))
        if found != wanted:
            return f"{key} is {found!r} there, {wanted!r} now"
    try:
        scenario_text = (directory / "scenario.toml").read_text(encoding="utf-8")
    except OSError:
        return "its scenario.toml cannot be read"
    if scenario_text != testbeds.of(spec.scenario).scenario_to_toml(spec.scenario):
        return f"its scenario.toml differs from scenario {spec.scenario.name!r} as resolved now"
    return None


def is_complete(spec: RunSpec, out: Path) -> bool:
    """Whether ``spec``'s run directory holds a finished run of exactly this spec.

    The summary must exist and match the spec's dispatcher id, seed, horizon, dispatcher
    kwargs, loaded policy and evaluation flag (see :func:`differs`); the resolved scenario
    TOML must be identical; a policy the spec saves must exist, and so must the ``trace.npz``
    of a traced spec (a trace changes no result, so a traced run is also a complete untraced
    one).
    """
    directory = spec.directory(out)
    if not (directory / "summary.json").is_file() or differs(spec, out) is not None:
        return False
    if spec.trace and not (directory / TRACE_FILE).exists():
        return False
    return spec.save_policy is None or spec.save_policy.exists()


def row_of(directory: Path) -> dict[str, Any] | None:
    """The ``results.csv`` row of a run directory; None while it holds no outcome."""
    summary = _read_json(directory / "summary.json")
    if summary is not None:
        return row_from_summary(summary)
    error = _read_json(directory / "error.json")
    if error is not None:
        return row_from_error(error)
    return None


def collect_rows(out: Path, specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """The rows of every run directory under ``out``: the sweep's in spec order, then others.

    Runs of earlier sweeps into the same directory stay in ``results.csv`` (the report reads
    every run directory too), sorted by their path.
    """
    rows = []
    seen = set()
    for spec in specs:
        directory = spec.directory(out)
        seen.add(directory.resolve())
        row = row_of(directory)
        if row is not None:
            rows.append(row)
    for directory in run_directories(out):
        if directory.resolve() not in seen:
            row = row_of(directory)
            if row is not None:
                rows.append(row)
    return rows


def write_results(out: Path, rows: Iterable[dict[str, Any]]) -> None:
    """Write ``out/results.csv`` atomically."""
    write_atomic(
        out / RESULTS, to_csv(RESULT_COLUMNS, ([row[c] for c in RESULT_COLUMNS] for row in rows))
    )


class SweepProgress:
    """The progress bar over a sweep's runs (tqdm, on stderr), or one line per finished run.

    The bar counts runs in fractions: a run in progress contributes the share of its horizon
    simulated so far, so the estimate of the time left moves during long runs, and the bar's
    postfix shows each run in flight with its own percentage.

    Args:
        specs: the sweep's specs, by index.
        total: runs to do.
        bar: draw a bar (when stderr is a terminal and not ``--quiet``).
        quiet: print nothing per run.
        stream: where to write (stderr).
    """

    def __init__(
        self,
        specs: Sequence[RunSpec],
        total: int,
        *,
        bar: bool,
        quiet: bool,
        stream: TextIO | None = None,
    ) -> None:
        self._specs = specs
        self._total = total
        self._quiet = quiet
        self._stream = stream if stream is not None else sys.stderr
        self._lock = threading.Lock()
        self._fraction: dict[int, float] = {}
        self._finished = 0
        self._bar: Any = None
        if bar and not quiet and total > 0:
            from tqdm import tqdm

            # No monitor thread: pool workers are forked while the bar exists.
            tqdm.monitor_interval = 0
            self._bar = tqdm(
                total=total,
                unit="run",
                file=self._stream,
                dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n:.1f}/{total_fmt} runs "
                "[{elapsed}<{remaining}{postfix}]",
            )

    def advance(self, index: int, t_s: float) -> None:
        """Run ``index`` has simulated ``t_s`` seconds."""
        if self._bar is None:
            return
        with self._lock:
            self._fraction[index] = min(1.0, t_s / self._specs[index].horizon_s)
            self._show_in_flight()
            self._move()

    def _move(self) -> None:
        # The bar's count is recomputed, never accumulated, so rounding cannot push it past
        # the total: finished runs plus the fractions of the runs in flight.
        n = self._finished + sum(f for f in self._fraction.values() if f < 1.0)
        n = min(float(self._total), n)
        delta = n - self._bar.n
        if delta > 0:
            self._bar.update(delta)
        if self._finished == self._total:
            self._bar.n = self._total
            self._bar.refresh()

    def _show_in_flight(self) -> None:
        flying = [
            f"{self._specs[i].recipe.name}/s{self._specs[i].seed} {f:.0%}"
            for i, f in sorted(self._fraction.items())
            if f < 1.0
        ]
        self._bar.set_postfix_str(", ".join(flying[:4]), refresh=False)

    def finished(self, index: int, row: dict[str, Any]) -> None:
        """Run ``index`` has finished with ``row``."""
        with self._lock:
            self._finished += 1
            spec = self._specs[index]
            if row["status"] == "ok":
                line = (
                    f"[{self._finished}/{self._total}] {spec.scenario.name} {spec.recipe.id} "
                    f"seed {spec.seed}: {_headline(row)} "
                    f"in {row['wall_s']:.1f} s"
                )
            else:
                line = (
                    f"[{self._finished}/{self._total}] {spec.scenario.name} {spec.recipe.id} "
                    f"seed {spec.seed}: FAILED: {row['error']}"
                )
            if self._bar is not None:
                self._fraction[index] = 1.0
                self._show_in_flight()
                self._move()
                if row["status"] != "ok":
                    self._bar.write(line, file=self._stream)
            elif not self._quiet:
                print(line, file=self._stream, flush=True)

    def close(self) -> None:
        """Close the bar."""
        if self._bar is not None:
            self._bar.close()


@dataclass
class SweepResult:
    """What a sweep did.

    Attributes:
        rows: ``results.csv`` as rebuilt from the run directories.
        ran: rows of the runs executed now, by spec index.
        skipped: specs already complete (``--resume``).
        failed: names and errors of the sweep's runs that failed.
        interrupted: Ctrl-C stopped the sweep.
    """

    rows: list[dict[str, Any]] = field(default_factory=list)
    ran: dict[int, dict[str, Any]] = field(default_factory=dict)
    skipped: list[RunSpec] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)
    interrupted: bool = False


def run_sweep(
    specs: Sequence[RunSpec],
    out: Path,
    executor: Executor,
    *,
    resume: bool,
    bar: bool,
    quiet: bool,
) -> SweepResult:
    """Run ``specs`` into ``out`` on ``executor``; rebuild ``results.csv`` whatever happens.

    With ``resume``, runs already complete are skipped. Ctrl-C stops the executor, loses only
    the runs in flight, and returns with ``interrupted`` set.
    """
    return run_sweeps([(specs, out)], executor, resume=resume, bar=bar, quiet=quiet)[0]


def run_sweeps(
    sweeps: Sequence[tuple[Sequence[RunSpec], Path]],
    executor: Executor,
    *,
    resume: bool,
    bar: bool,
    quiet: bool,
    longest_first: bool = False,
) -> list[SweepResult]:
    """Run several sweeps (their specs, each into its own folder) on one executor, as one.

    Every run of every sweep is handed to the executor at once, so no worker idles while
    the last runs of one sweep finish before the next sweep starts; one progress bar counts
    them all. With ``longest_first`` the runs start in order of ``expected_cost``, the
    costliest first (the longest-processing-time rule: the sweep's end is not held up by a
    long run started last); otherwise in order. The results are the same either way: each
    run depends only on its spec. Each folder's ``results.csv`` is rebuilt whatever happens.
    """
    results = [SweepResult() for _ in sweeps]
    everything: list[RunSpec] = []
    jobs: list[Job] = []
    owner: list[tuple[int, int]] = []  # global index -> (sweep, index in that sweep)
    for number, (specs, out) in enumerate(sweeps):
        for index, spec in enumerate(specs):
            owner.append((number, index))
            everything.append(spec)
            if resume and is_complete(spec, out):
                results[number].skipped.append(spec)
            else:
                jobs.append((len(everything) - 1, spec, out))
        out.mkdir(parents=True, exist_ok=True)
    if longest_first:
        jobs.sort(key=lambda job: -expected_cost(job[1]))  # stable: ties keep their order
    progress = SweepProgress(everything, len(jobs), bar=bar, quiet=quiet)
    interrupted = False
    try:
        with executor:
            for index, row in executor.run(jobs, progress.advance):
                number, own = owner[index]
                results[number].ran[own] = row
                progress.finished(index, row)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        progress.close()
        for result, (specs, out) in zip(results, sweeps, strict=True):
            result.rows = collect_rows(out, specs)
            write_results(out, result.rows)
    for result, (specs, _) in zip(results, sweeps, strict=True):
        result.interrupted = interrupted
        for index, row in sorted(result.ran.items()):
            if row["status"] != "ok" or row["error"]:  # a run whose policy was not saved too
                result.failed.append((specs[index].name, str(row["error"])))
    return results


def expected_cost(spec: RunSpec) -> float:
    """A run's expected cost, to order runs by: its simulated horizon, times 4 for a
    learner (a run that saves a policy or whose dispatcher learns, by the registry's
    family). Only the order of runs depends on it, never a result."""
    learns = spec.save_policy is not None or spec.recipe.family == "learner"
    return spec.horizon_s * (4.0 if learns else 1.0)


def same_values(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two rows agree on everything but wall time (for tests and checks)."""
    return normalise_json({k: v for k, v in a.items() if not k.startswith("wall")}) == (
        normalise_json({k: v for k, v in b.items() if not k.startswith("wall")})
    )
