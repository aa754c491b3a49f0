"""``python -m fms.envs.vector_bench``: ``AGV-v0`` vectorised, against one environment.

``AGV-v0`` is stepped ``steps`` times three ways, with the same policy (a uniformly random
action among those each observation's mask allows):

* one environment (``gymnasium.make``, unwrapped: ``AgvEnv`` itself), in this process;
* ``gymnasium.make_vec(..., vectorization_mode="async")`` with one environment per worker
  process (Gymnasium's ``AsyncVectorEnv``, ``workers`` of them);
* ``gymnasium.make_vec("fms.envs:AGV-batched-v0", ..., workers=...)``:
  ``fms.envs.gym_vector.AgvVectorEnv``, ``num_envs`` environments shared among the same
  number of worker processes.

Every path steps the same ``num_envs`` plants from their resets, the same number of steps
each. The figures are environment steps (a vector step of n environments counts n) per wall-clock
second spent inside ``step`` and ``reset`` (the vectors' work is done in other processes, so
CPU time of this process would not measure it; the policy's own time is left out of every
path), and each vector's ratio to one environment. The paths alternate and the best of
``repeat`` runs is kept. Issue 23's target: 1.7x with two workers on two cores.

Beside them, the async vector stepping an environment that does nothing (same spaces, same
info keys, no plant): Gymnasium's own cost per step, pipes, pickling and process wake-ups.
Its rate bounds what any environment reaches through ``AsyncVectorEnv``: when one plant step
costs less than that round trip, two workers cannot beat one process.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np

from fms.control import Level
from fms.envs.core import Observer, one_agv
from fms.layout import load_layout
from fms.scenario import Scenario, ScenarioError, load_scenario

WORKERS = 2
"""Worker processes of each vector (Gymnasium's: one environment each)."""

NUM_ENVS = 32
"""Environments of ``AgvVectorEnv`` (shared among ``WORKERS`` processes)."""

TARGET_RATIO = 1.7
"""Issue 23's target: a vector's steps/s over one environment's, with two workers."""


def random_legal(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    """Per row of ``masks`` (..., n), a uniformly random index among the row's 1s.

    Every row must allow at least one action (idle always is).
    """
    counts = np.cumsum(masks, axis=-1)
    # The j-th legal action, j uniform in 1..(legal actions of the row).
    pick = np.floor(rng.random((*masks.shape[:-1], 1)) * counts[..., -1:]) + 1
    return (counts < pick).sum(axis=-1)


class NullAgvEnv(gymnasium.Env[dict[str, np.ndarray], np.int64]):
    """``AGV-v0``'s spaces, observation and info keys, with no plant behind them.

    What ``AsyncVectorEnv`` costs per step by itself: every step returns the reset's
    observation (a fresh copy), reward 0 and the info keys ``AGV-v0`` carries.

    Args:
        scenario: the scenario whose one-AGV spaces to copy.
        level: the action level.
    """

    def __init__(self, *, scenario: Scenario, level: Level) -> None:
        plant_scenario = one_agv(scenario)
        observer = Observer(
            plant_scenario, load_layout(plant_scenario.layout), level=level, count_cap=9
        )
        self.observation_space = observer.observation_space  # type: ignore[assignment]
        self.action_space = observer.action_space
        self._observation = observer.observation_space.sample()
        self._observation["action_mask"][:] = 1
        self._info = {"time_s": 0.0, "assemblies_delivered": 0, "throughput_per_min": 0.0}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The fixed observation."""
        super().reset(seed=seed)
        return {k: v.copy() for k, v in self._observation.items()}, dict(self._info)

    def step(
        self, action: np.int64 | int
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """The fixed observation again, reward 0, never done."""
        observation = {k: v.copy() for k, v in self._observation.items()}
        return observation, 0.0, False, False, dict(self._info)


@dataclass(frozen=True)
class VectorTiming:
    """The figures of one level.

    Attributes:
        level: the action level.
        steps: environment steps per path (a vector's summed over its environments).
        num_envs: environments of ``AgvVectorEnv``.
        one_s: best time of one environment.
        async_s: best time of ``make_vec`` async (one environment per worker).
        batched_s: best time of ``AgvVectorEnv`` through ``make_vec``.
        floor_s: best time of the async vector over ``NullAgvEnv``.
    """

    level: str
    steps: int
    num_envs: int
    one_s: float
    async_s: float
    batched_s: float
    floor_s: float

    @property
    def async_ratio(self) -> float:
        """The async vector's steps/s over one environment's."""
        return self.one_s / self.async_s

    @property
    def batched_ratio(self) -> float:
        """``AgvVectorEnv``'s steps/s over one environment's."""
        return self.one_s / self.batched_s

    @property
    def bound(self) -> float:
        """The ratio the async vector would reach if a plant step cost nothing: its floor's
        steps/s over one environment's."""
        return self.one_s / self.floor_s


def _one_env(scenario: Scenario, level: Level, plants: int, per_plant: int, seed: int) -> float:
    # Unwrapped (make's order and passive checkers cost a little per step): the very
    # environment AgvVectorEnv steps, so its ratio is not flattered by the wrappers.
    env = gymnasium.make("fms.envs:AGV-v0", scenario=scenario, level=level).unwrapped
    rng = np.random.default_rng(seed)
    clock = time.perf_counter
    inside = 0.0
    for plant in range(plants):
        observation, _ = env.reset(seed=seed + plant)
        for _ in range(per_plant):
            action = int(random_legal(rng, observation["action_mask"]))
            start = clock()
            observation, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                observation, _ = env.reset()
            inside += clock() - start
    env.close()
    return inside


def _vector(env: gymnasium.vector.VectorEnv, plants: int, per_plant: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    n = env.num_envs
    clock = time.perf_counter
    inside = 0.0
    try:
        # The same plants as one environment steps, n at a time.
        for first in range(0, plants, n):
            observation, _ = env.reset(seed=[seed + first + j for j in range(n)])  # type: ignore[arg-type]
            for _ in range(per_plant):
                actions = random_legal(rng, observation["action_mask"])
                start = clock()
                # Autoreset (next step, as Gymnasium's vectors do) restarts an ended episode.
                observation, *_ = env.step(actions)
                inside += clock() - start
    finally:
        env.close()
    return inside


def _async_agv(scenario: Scenario, level: Level, workers: int) -> gymnasium.vector.VectorEnv:
    return gymnasium.make_vec(
        "fms.envs:AGV-v0",
        num_envs=workers,
        vectorization_mode="async",
        scenario=scenario,
        level=level,
    )


def _batched_agv(
    scenario: Scenario, level: Level, workers: int, num_envs: int
) -> gymnasium.vector.VectorEnv:
    return gymnasium.make_vec(
        "fms.envs:AGV-batched-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        workers=workers,
        scenario=scenario,
        level=level,
    )


def _async_null(scenario: Scenario, level: Level, workers: int) -> gymnasium.vector.VectorEnv:
    def make() -> gymnasium.Env[Any, Any]:
        return NullAgvEnv(scenario=scenario, level=level)

    return gymnasium.vector.AsyncVectorEnv([make] * workers)


def run_vector_bench(
    scenario: Scenario,
    *,
    seed: int,
    steps: int,
    repeat: int,
    workers: int = WORKERS,
    num_envs: int = NUM_ENVS,
    levels: Sequence[Level] = (Level.TASK, Level.PRIMITIVE),
) -> list[VectorTiming]:
    """Every level: one environment, the async vector, ``AgvVectorEnv``, the floor,
    alternately, ``repeat`` times.

    Every path does the same work: ``num_envs`` plants (seeds ``seed`` onwards) stepped
    ``steps // num_envs`` times each from their reset (a step early in an episode costs more
    than one late in it), one after another in one environment, ``workers`` at a time in the
    async vector, all at once in ``AgvVectorEnv``.
    """
    if num_envs % workers:
        raise ValueError(f"num_envs ({num_envs}) must be a multiple of workers ({workers})")
    per_plant = steps // num_envs
    if per_plant < 1:
        raise ValueError(f"steps must be at least num_envs ({num_envs})")
    timings = []
    for level in levels:
        one: list[float] = []
        asynchronous: list[float] = []
        batched: list[float] = []
        floor: list[float] = []
        for _ in range(repeat):
            one.append(_one_env(scenario, level, num_envs, per_plant, seed))
            asynchronous.append(
                _vector(_async_agv(scenario, level, workers), num_envs, per_plant, seed)
            )
            batched.append(
                _vector(_batched_agv(scenario, level, workers, num_envs), num_envs, per_plant, seed)
            )
            floor.append(_vector(_async_null(scenario, level, workers), num_envs, per_plant, seed))
        timings.append(
            VectorTiming(
                level=level.value,
                steps=num_envs * per_plant,
                num_envs=num_envs,
                one_s=min(one),
                async_s=min(asynchronous),
                batched_s=min(batched),
                floor_s=min(floor),
            )
        )
    return timings


def format_vector_table(timings: Sequence[VectorTiming], *, workers: int = WORKERS) -> str:
    """The figures as a text table, with the verdict on the target."""
    lines = [
        f"AGV-v0 vectorised with {workers} workers, against one environment "
        f"(steps per wall-clock second inside step/reset)",
        f"{'level':<11}{'steps':>8}{'one env/s':>11}{'async/s':>10}{'ratio':>7}"
        f"{'AgvVectorEnv/s':>16}{'envs':>6}{'ratio':>7}{'async floor/s':>15}{'bound':>7}",
    ]
    for t in timings:
        lines.append(
            f"{t.level:<11}{t.steps:>8}{t.steps / t.one_s:>11,.0f}"
            f"{t.steps / t.async_s:>10,.0f}{t.async_ratio:>7.2f}"
            f"{t.steps / t.batched_s:>16,.0f}{t.num_envs:>6}{t.batched_ratio:>7.2f}"
            f"{t.steps / t.floor_s:>15,.0f}{t.bound:>7.2f}"
        )
    lines.append(
        "async = make_vec(vectorization_mode='async'), one environment per worker; "
        "AgvVectorEnv = make_vec('fms.envs:AGV-batched-v0', workers=...); "
        "ratio = its steps/s over one env's; floor = the async vector over an environment "
        "that does nothing; bound = floor / one env"
    )
    lines.append(verdict(timings))
    return "\n".join(lines)


def verdict(timings: Sequence[VectorTiming]) -> str:
    """Whether ``AgvVectorEnv`` reached the target at every level."""
    worst = min(t.batched_ratio for t in timings)
    met = "met" if worst >= TARGET_RATIO else "NOT met"
    return (
        f"AgvVectorEnv: at least {worst:.2f}x one environment's steps/s "
        f"(target {TARGET_RATIO}x: {met})"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its table."""
    parser = argparse.ArgumentParser(
        prog="python -m fms.envs.vector_bench",
        description="AGV-v0 vectorised (async, AgvVectorEnv) against one environment.",
    )
    parser.add_argument("--scenario", default="paper", help="scenario name or TOML path")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--steps", type=int, default=32_000, help="environment steps per path")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each path; best kept")
    parser.add_argument("--workers", type=int, default=WORKERS)
    parser.add_argument("--num-envs", type=int, default=NUM_ENVS, help="AgvVectorEnv's")
    parser.add_argument(
        "--level", choices=["task", "primitive", "both"], default="both", help="action level"
    )
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.workers < 1 or args.num_envs < 1:
        parser.error("--repeat, --workers and --num-envs must be >= 1")
    levels = (Level.TASK, Level.PRIMITIVE) if args.level == "both" else (Level(args.level),)
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        timings = run_vector_bench(
            scenario,
            seed=args.seed,
            steps=args.steps,
            repeat=args.repeat,
            workers=args.workers,
            num_envs=args.num_envs,
            levels=levels,
        )
    except ValueError as error:
        parser.error(str(error))
    print(f"scenario {scenario.name}, seed {args.seed}, best of {args.repeat}")
    print(format_vector_table(timings, workers=args.workers))
    return 0


__all__ = [
    "NUM_ENVS",
    "TARGET_RATIO",
    "WORKERS",
    "NullAgvEnv",
    "VectorTiming",
    "format_vector_table",
    "main",
    "random_legal",
    "run_vector_bench",
    "verdict",
]


if __name__ == "__main__":
    sys.exit(main())
