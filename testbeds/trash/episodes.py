"""A trash run as episodes: the world a scenario makes, one time-series row per episode and
the run's measures (``docs/trash.md`` section 7)."""

from __future__ import annotations

from typing import Any

import numpy as np

from testbeds.trash.scenario import TrashScenario
from testbeds.trash.world import (
    FIGURE_1,
    N_CANS,
    Episode,
    TrashWorld,
    floor_plan,
    served_labels,
)

TIMESERIES_COLUMNS = (
    "t_steps",
    "episode",
    "steps",
    "finished",
    "behaviours",
    "t1_robot",
    "t2_robot",
)
"""Columns of a trash run's ``timeseries.csv``, one row per episode: the run's clock at the
episode's end, its number (from 1), its steps, whether it was done (1) or cut (0), the
behaviours the robots started, and the robot (1-based, 0 for none) that put each can's trash
in the Dump."""

PAPER_SPLIT = (2, 1)
"""Figure 2's split: T1 served by A2, T2 by A1 (the robot nearer each can's room)."""


def make_world(scenario: TrashScenario, *, single_robot: bool) -> TrashWorld:
    """The scenario's world: every robot of ``robots.start``, or one from ``single_start``."""
    starts = (scenario.robots.single_start,) if single_robot else scenario.robots.start
    return TrashWorld(
        FIGURE_1, starts=starts, durations=scenario.durations, capacity=scenario.robots.capacity
    )


def row(clock: int, number: int, episode: Episode) -> tuple[float, ...]:
    """The time-series row of the ``number``-th episode, ended at ``clock``."""
    return (
        float(clock),
        float(number),
        float(episode.steps),
        float(episode.finished),
        float(episode.behaviours),
        *(float(robot) for robot in episode.served),
    )


def summarize(
    scenario: TrashScenario,
    world: TrashWorld,
    episodes: list[Episode],
    *,
    steps: int,
    behaviours: int,
    policy: Episode | None,
) -> dict[str, Any]:
    """The run's figures (``docs/trash.md`` section 7)."""
    n = len(episodes)
    tail = episodes[n - max(1, round(n * scenario.metrics.tail_share)) :] if n else []
    mean = float(np.mean([e.steps for e in tail])) if tail else None
    done_tail = [e for e in tail if e.finished]
    served_share = {
        f"T{k + 1}": [
            sum(1 for e in done_tail if e.served[k] == robot + 1) / len(done_tail)
            if done_tail
            else None
            for robot in range(world.n_robots)
        ]
        for k in range(N_CANS)
    }
    split = (
        sum(1 for e in done_tail if e.served == PAPER_SPLIT) / len(done_tail)
        if done_tail and world.n_robots == 2
        else None
    )
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "testbed": "trash",
        "headline": "mean_steps_per_episode",
        "headline_value": mean,
        "headline_better": "lower",
        "measures": [
            "mean_steps_per_episode",
            "episodes",
            "mean_steps_per_episode_whole_run",
            "paper_split_share",
        ],
        "learning_curves": [{"x": "episode", "y": "steps", "log": True}],
        "horizon_unit": "steps",
        "steps": steps,
        "robots": world.n_robots,
        "primitive_actions": behaviours,
        "episodes": n,
        "episodes_finished": sum(1 for e in episodes if e.finished),
        "episodes_cut": sum(1 for e in episodes if not e.finished),
        "tail_episodes": len(tail),
        "mean_steps_per_episode": mean,
        "mean_steps_per_episode_whole_run": (
            float(np.mean([e.steps for e in episodes])) if episodes else None
        ),
        "first_episode_steps": episodes[0].steps if episodes else None,
        "served_share": served_share,
        "paper_split_share": split,
    }
    if policy is not None:
        summary["policy_episode"] = {
            "steps": policy.steps,
            "finished": policy.finished,
            "served": list(policy.served),
        }
        # What the report draws (reports.routes): the learned policy as Figure 2 draws it.
        summary["routes"] = {
            "title": f"{policy.steps} steps" + ("" if policy.finished else ", cut"),
            "caption": (
                "The learned policy as the paper's Figure 2 draws it: the episode played "
                "frozen after the run, each robot's route (A1 blue, A2 red) and the cans it "
                "put in the Dump."
            ),
            "plan": floor_plan(world.layout),
            "paths": [[list(cell) for cell in path] for path in policy.paths],
            "labels": served_labels(policy.served, world.n_robots),
        }
    return summary
