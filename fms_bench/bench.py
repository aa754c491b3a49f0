"""Benchmarks: the model's speed (``fms-bench bench``) and a sweep's (``bench-sweep``).

``bench`` times the model and a bare SimPy loop in the same process, alternately, best of
``repeat``: the ratio of the two costs is what to read on a noisy machine; the absolute rates
move with the machine. ``bench --workload protocol`` times the runs the protocol trains with
(``paper-slow``, 200,000 s, periodic planning and the final consolidation): long tables and
planning weigh more there than in the short default run. ``bench --trace`` times the same
run untraced and traced the same way and reports the ratio and the trace's size per
simulated hour. ``bench-sweep`` times one sweep end to end (executor start-up and shut-down
included) with each executor configuration, so the speed-up from more workers is what a
user gets, not what the runs alone would give.
"""

from __future__ import annotations

import os
import resource
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import simpy

from dispatchers import make, resolve
from fms.control import ProcessGenerator
from fms.run import simulate
from fms.scenario import Scenario
from fms.trace import TRACE_FILE, save_trace
from fms_bench.executors import make_executor
from fms_bench.runner import RunSpec
from fms_bench.sweep import run_sweep


@dataclass(frozen=True)
class BenchResult:
    """The benchmark's figures.

    Attributes:
        primitive_actions: primitive AGV actions in one model run.
        model_s: best wall time of the model run.
        bare_s: best wall time of a bare SimPy loop of as many timeout events.
        throughput_per_min: the run's throughput (the same every repeat: it is seeded).
        peak_rss_mib: the process's peak resident memory after the runs, MiB.
        dispatcher_stats: the dispatcher's ``stats()`` after its run (learners' tables).
    """

    primitive_actions: int
    model_s: float
    bare_s: float
    throughput_per_min: float = 0.0
    peak_rss_mib: float = 0.0
    dispatcher_stats: dict[str, object] | None = None

    @property
    def actions_per_s(self) -> float:
        """Primitive AGV actions simulated per wall-clock second."""
        return self.primitive_actions / self.model_s

    @property
    def bare_events_per_s(self) -> float:
        """Bare SimPy timeout events per wall-clock second."""
        return self.primitive_actions / self.bare_s

    @property
    def cost_ratio(self) -> float:
        """Model cost per primitive action, in bare SimPy events."""
        return self.model_s / self.bare_s


def _bare_loop(events: int) -> float:
    env = simpy.Environment()

    def process() -> ProcessGenerator:
        timeout = env.timeout
        for _ in range(events):
            yield timeout(0.001)

    env.process(process())
    start = time.perf_counter()
    env.run()
    return time.perf_counter() - start


WORKLOADS = ("run", "protocol")
"""What ``fms-bench bench`` times: a run as ``fms-bench run`` makes it (``"run"``), or a
training run of the protocol (``"protocol"``: ``fms-bench train``'s, its periodic planning
and the consolidation that ends it timed too)."""

PROTOCOL_SCENARIO = "paper-slow"
"""The protocol's training scenario (docs/learners.md: ``fms-bench train --scenario
paper-slow ... --horizon 200000``)."""

PROTOCOL_HORIZON_S = 200_000.0
"""The protocol's training horizon, simulated seconds."""


def run_bench(
    scenario: Scenario,
    *,
    dispatcher: str,
    seed: int,
    horizon_s: float,
    repeat: int,
    train: bool = False,
) -> BenchResult:
    """Time the model and the bare loop ``repeat`` times each, alternately; keep the best.

    With ``train`` the model's time also covers what ends a training run before its policy
    is saved (a learner's ``end_training``: the final planning sweeps), as in
    ``fms-bench train``.
    """
    dispatcher_id = resolve(dispatcher).id
    model_times = []
    bare_times = []
    actions = 0
    throughput = 0.0
    stats = None
    for _ in range(repeat):
        controller = make(dispatcher_id)
        start = time.perf_counter()
        result = simulate(scenario, controller, seed=seed, horizon_s=horizon_s)
        end_training = getattr(controller, "end_training", None)
        if train and callable(end_training):
            end_training()
        model_times.append(time.perf_counter() - start)
        actions = int(result.summary["primitive_actions"])  # type: ignore[call-overload]
        throughput = float(result.summary["throughput_per_min"])  # type: ignore[arg-type]
        stats_method = getattr(controller, "stats", None)
        stats = stats_method() if callable(stats_method) else None
        del result, controller
        bare_times.append(_bare_loop(actions))
    # ru_maxrss is in KiB on Linux.
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return BenchResult(
        primitive_actions=actions,
        model_s=min(model_times),
        bare_s=min(bare_times),
        throughput_per_min=throughput,
        peak_rss_mib=peak,
        dispatcher_stats=stats,
    )


@dataclass(frozen=True)
class TraceBenchResult:
    """What tracing costs: one run untraced and traced, alternately, best of ``repeat``.

    Attributes:
        untraced_s: best wall time of the untraced run.
        traced_s: best wall time of the traced run, recording only.
        traced_saved_s: best wall time of the traced run with its ``trace.npz`` written.
        agv_rows: rows of the trace's AGV table.
        levels_rows: rows of its levels table.
        file_bytes: size of ``trace.npz``.
        horizon_s: simulated seconds of the run.
    """

    untraced_s: float
    traced_s: float
    traced_saved_s: float
    agv_rows: int
    levels_rows: int
    file_bytes: int
    horizon_s: float

    @property
    def ratio(self) -> float:
        """Wall time of a traced run, trace written, over an untraced run's."""
        return self.traced_saved_s / self.untraced_s

    @property
    def bytes_per_hour(self) -> float:
        """Size of ``trace.npz`` per simulated hour."""
        return self.file_bytes * 3600.0 / self.horizon_s


def run_trace_bench(
    scenario: Scenario, *, dispatcher: str, seed: int, horizon_s: float, repeat: int
) -> TraceBenchResult:
    """Time the run untraced and traced ``repeat`` times each, alternately; keep the best.

    Both go through ``fms.run.simulate``; the traced one also writes its trace to a
    temporary ``trace.npz``, as ``fms-bench run --trace`` does.
    """
    dispatcher_id = resolve(dispatcher).id
    plain: list[float] = []
    traced: list[float] = []
    saved: list[float] = []
    agv_rows = levels_rows = size = 0
    with tempfile.TemporaryDirectory(prefix="fms-bench-trace-") as tmp:
        path = Path(tmp) / TRACE_FILE
        for _ in range(repeat):
            start = time.perf_counter()
            simulate(scenario, make(dispatcher_id), seed=seed, horizon_s=horizon_s)
            plain.append(time.perf_counter() - start)
            start = time.perf_counter()
            result = simulate(
                scenario, make(dispatcher_id), seed=seed, horizon_s=horizon_s, trace=True
            )
            traced.append(time.perf_counter() - start)
            assert result.trace is not None
            save_trace(result.trace, path)
            saved.append(time.perf_counter() - start)
            agv_rows, levels_rows = len(result.trace.agv_time_s), len(result.trace.levels_time_s)
            size = path.stat().st_size
            del result
    return TraceBenchResult(
        untraced_s=min(plain),
        traced_s=min(traced),
        traced_saved_s=min(saved),
        agv_rows=agv_rows,
        levels_rows=levels_rows,
        file_bytes=size,
        horizon_s=horizon_s,
    )


@dataclass(frozen=True)
class SweepTiming:
    """One configuration of the sweep benchmark.

    Attributes:
        executor: ``"local"`` or ``"dask"``.
        workers: worker processes.
        wall_s: wall time of the whole sweep, executor start-up and shut-down included.
        runs: runs in the sweep.
        run_wall_s: the runs' own wall times, summed.
        cpu_s: CPU time of this process and its finished child processes (the workers).
        load: the machine's 1-minute load average when the sweep started; other work on the
            machine shows here, and slows a sweep with as many workers as cores.
    """

    executor: str
    workers: int
    wall_s: float
    runs: int
    run_wall_s: float
    cpu_s: float
    load: float


def time_sweep(specs: list[RunSpec], *, executor: str, workers: int, out: Path) -> SweepTiming:
    """Run ``specs`` into ``out`` with one executor configuration and time it end to end."""
    load = os.getloadavg()[0]
    cpu = _cpu_s()
    start = time.perf_counter()
    runner = make_executor(executor, workers=workers, n_jobs=len(specs), scheduler=None)
    result = run_sweep(specs, out, runner, resume=False, bar=False, quiet=True)
    wall = time.perf_counter() - start
    cpu = _cpu_s() - cpu
    failed = [name for name, _ in result.failed]
    if failed or result.interrupted:
        raise RuntimeError(f"benchmark runs failed: {', '.join(failed) or 'interrupted'}")
    return SweepTiming(
        executor=executor,
        workers=workers,
        wall_s=wall,
        runs=len(specs),
        run_wall_s=sum(float(row["wall_s"]) for row in result.ran.values()),
        cpu_s=cpu,
        load=load,
    )


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
