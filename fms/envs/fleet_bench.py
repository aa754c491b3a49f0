"""``python -m fms.envs.fleet_bench``: FleetDispatch-v0's decisions per second, beside the AEC
environment's steps per second on the same scenario.

The fleet environment is driven by a random masked policy (a uniform choice among the actions
its mask allows, from a seeded generator), the interface's cost with no learner in the way;
the AEC environment by ``fms.envs.bench``'s task-level nearest-request controller, whose
figure ``python -m fms.envs.bench`` prints. Both are CPU seconds of this process
(``time.process_time``), the best of ``--repeat`` runs, so other work on a shared machine
does not count.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

from fms.control import Level
from fms.envs.bench import NearestTask, run_workload
from fms.envs.fleet_env import FleetDispatchEnv
from fms.layout import load_layout
from fms.scenario import Scenario, ScenarioError, load_scenario

TARGET_DECISIONS_PER_S = 10_000
"""FleetDispatch-v0's speed target under a random masked policy (the aim: 30,000)."""


def fleet_decisions_per_s(
    scenario: Scenario, *, seed: int, horizon_s: float, repeat: int, openings: bool = True
) -> tuple[int, float]:
    """(decisions of one episode, best decisions per CPU second) under a random masked
    policy."""
    best = float("inf")
    decisions = 0
    layout = load_layout(scenario.layout)
    for _ in range(repeat):
        env = FleetDispatchEnv(
            scenario=scenario, horizon_s=horizon_s, layout=layout, openings=openings
        )
        rng = np.random.default_rng(seed)
        start = time.process_time()
        env.reset(seed=seed)
        decisions, done = 0, False
        while not done:
            allowed = np.flatnonzero(env.action_masks())
            _, _, _, done, _ = env.step(int(allowed[int(rng.integers(len(allowed)))]))
            decisions += 1
        best = min(best, time.process_time() - start)
    return decisions, decisions / best


def main(argv: Sequence[str] | None = None) -> int:
    """Print both figures and whether the fleet environment meets its target."""
    parser = argparse.ArgumentParser(
        prog="python -m fms.envs.fleet_bench",
        description="FleetDispatch-v0 decisions/s (random masked policy) beside the AEC env.",
    )
    parser.add_argument("--scenario", default="paper-fleet", help="scenario name or TOML path")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--horizon", type=float, default=20_000.0, help="simulated seconds")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each; best kept")
    args = parser.parse_args(argv)
    if args.repeat < 1 or not args.horizon > 0:
        parser.error("--repeat must be >= 1 and --horizon > 0")
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    decisions, rate = fleet_decisions_per_s(
        scenario, seed=args.seed, horizon_s=args.horizon, repeat=args.repeat
    )
    aec = run_workload(
        "task / nearest",
        NearestTask,
        Level.TASK,
        scenario,
        load_layout(scenario.layout),
        seed=args.seed,
        horizon_s=args.horizon,
        repeat=args.repeat,
    )
    print(
        f"scenario {scenario.name}, seed {args.seed}, horizon {args.horizon:g} s, "
        f"best of {args.repeat}; per CPU second"
    )
    print(f"FleetDispatch-v0, random masked policy: {rate:>9,.0f} decisions/s ({decisions} a run)")
    print(
        f"AEC env, task level, nearest request:   {aec.aec_steps_per_s:>9,.0f} steps/s "
        f"(in process {aec.in_process_steps_per_s:,.0f}/s, ratio {aec.ratio:.2f})"
    )
    verdict = "met" if rate >= TARGET_DECISIONS_PER_S else "NOT met"
    print(f"target {TARGET_DECISIONS_PER_S:,} decisions/s: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
