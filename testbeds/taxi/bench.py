"""Speed and table sizes of the taxi learners: ``python -m testbeds.taxi.bench``.

Times each learner on ``taxi-rate10`` with 2, 3 and 4 taxis, in chunks of steps, and prints
the primitive steps per second (every taxi's action counts one) over the whole run and over
its last chunk (learning has settled there: most steps are navigation), with the learned
table entries and the values an agent can hold. A benchmark that prints, not a timed test:
the figures depend on the machine and on what else runs on it (the load is printed); the
steps per CPU second (``time.process_time``) are less disturbed by other work than the wall
clock's.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from testbeds.taxi.learners import TaxiHRL
from testbeds.taxi.rules import NearestPassenger
from testbeds.taxi.scenario import load_scenario
from testbeds.taxi.sim import TaxiSim


def time_run(controller: Any, *, taxis: int, steps: int, chunks: int, seed: int) -> dict[str, Any]:
    """Run ``controller`` for ``steps`` steps in ``chunks`` timed chunks."""
    scenario = dataclasses.replace(load_scenario("taxi-rate10"), taxis=taxis)
    sim = TaxiSim(scenario, controller, seed=seed)
    times = []
    cpu = []
    for k in range(1, chunks + 1):
        start, start_cpu = time.perf_counter(), time.process_time()
        sim.run(steps * k // chunks)
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    chunk_actions = steps // chunks * taxis
    stats = controller.stats() if hasattr(controller, "stats") else {}
    return {
        "actions_per_s": steps * taxis / sum(times),
        "last_chunk_actions_per_s": chunk_actions / times[-1],
        "actions_per_cpu_s": steps * taxis / sum(cpu),
        "last_chunk_actions_per_cpu_s": chunk_actions / cpu[-1],
        "table_entries": stats.get("table_entries"),
        "values_per_agent": stats.get("values_per_agent"),
        "throughput_per_5000_steps": sim.summary()["throughput_per_5000_steps"],
    }


def _compiled() -> str:
    """Whether the MAXQ agent and the taxi's graph run compiled (mypyc, ``setup.py``)."""
    import learners.maxq.fast
    import testbeds.taxi.graph

    modules = (learners.maxq.fast, testbeds.taxi.graph)
    flags = [Path(str(module.__file__)).suffix != ".py" for module in modules]
    if all(flags):
        return "compiled (mypyc)"
    return "partly compiled" if any(flags) else "Python source (not compiled)"


def main(argv: Sequence[str] | None = None) -> int:
    """Print the benchmark's table."""
    parser = argparse.ArgumentParser(prog="python -m testbeds.taxi.bench")
    parser.add_argument("--steps", type=int, default=200_000, help="steps per run")
    parser.add_argument("--chunks", type=int, default=10, help="timed chunks per run")
    parser.add_argument("--taxis", type=int, action="append", help="taxi counts (2, 3, 4)")
    parser.add_argument("--mode", action="append", help="learner modes (all by default)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="runs per row: the row is the run with the most steps per CPU second (best of "
        "N, as fms-bench bench), and 'median' the median of that figure over the N runs",
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat must be at least 1 (got {args.repeat})")
    counts = args.taxis or [2, 3, 4]
    modes = args.mode or ["nearest-passenger", "selfish", "coop", "com-coop"]
    load = os.getloadavg()[0]
    print(
        f"taxi-rate10, {args.steps:,} steps per run, seed {args.seed}, best of {args.repeat}, "
        f"load {load:.2f}, learners {_compiled()}"
    )
    print(
        f"{'learner':<18}{'taxis':>6}{'steps/s':>12}{'last chunk':>12}"
        f"{'steps/cpu-s':>13}{'last chunk':>12}{'median':>10}"
        f"{'entries':>11}{'values/agent':>14}{'thr/5000':>10}"
    )
    for mode in modes:
        for taxis in counts:
            rows = []
            for _ in range(args.repeat):
                controller: Any = (
                    NearestPassenger() if mode == "nearest-passenger" else TaxiHRL(mode=mode)
                )
                rows.append(
                    time_run(
                        controller,
                        taxis=taxis,
                        steps=args.steps,
                        chunks=args.chunks,
                        seed=args.seed,
                    )
                )
            row = max(rows, key=lambda r: r["actions_per_cpu_s"])
            median = statistics.median(r["actions_per_cpu_s"] for r in rows)
            entries = row["table_entries"]
            values = row["values_per_agent"]
            print(
                f"{mode:<18}{taxis:>6}{row['actions_per_s']:>12,.0f}"
                f"{row['last_chunk_actions_per_s']:>12,.0f}"
                f"{row['actions_per_cpu_s']:>13,.0f}"
                f"{row['last_chunk_actions_per_cpu_s']:>12,.0f}"
                f"{median:>10,.0f}"
                f"{entries if entries is not None else '-':>11}"
                f"{values if values is not None else '-':>14}"
                f"{row['throughput_per_5000_steps']:>10.1f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
